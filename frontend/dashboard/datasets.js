// Datasets: the registered files, an upload form, and a button that renders a dataset's clips
// (a render job on the workers) so that annotators can label it.

import { ApiError, getToken, api } from "../api.js";
import { hooks, seen } from "./state.js";
import { $, cells, rowButton, say } from "./ui.js";

export function renderDatasets() {
  $("datasets").querySelector("tbody").replaceChildren(
    ...seen.datasets.map((d) => {
      const ready = d.status !== "importing";
      const tr = cells(document.createElement("tr"), [
        ready ? d.name : `${d.name} (importing, job ${d.import_job_id})`,
        d.env_name,
        d.num_demos,
        d.summary?.steps ?? "",
        ready
          ? rowButton("Render clips", `Render clips of ${d.name}`, async () => {
              const made = await api("/jobs", { method: "POST", body: { kind: "render", dataset_id: d.id } });
              say(`Render job ${made.id} queued for ${d.name}: its segments get clips when it ends (Jobs).`);
            })
          : "",
      ]);
      tr.dataset.datasetId = d.id;
      return tr;
    }),
  );
}

async function upload(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const file = f.get("file");
  if (!(file instanceof File) || !file.size) throw new Error("choose an HDF5 file first");
  const body = new FormData();
  body.append("file", file);
  if (String(f.get("name") || "").trim()) body.append("name", String(f.get("name")).trim());
  say(`Uploading ${file.name} (${(file.size / 1e6).toFixed(1)} MB)...`);
  const r = await fetch("/api/datasets/upload", { method: "POST", headers: { Authorization: `Bearer ${getToken()}` }, body });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new ApiError(r.status, typeof data.detail === "string" ? data.detail : `upload failed (${r.status})`);
  const later = r.status === 202 ? " It is large: a worker imports it (the list shows when it is ready)." : "";
  say(`Dataset ${data.name} registered: ${data.num_demos} demos.${later}`);
  event.target.reset();
  await hooks.refresh();
}

export function wireDatasets() {
  $("upload-dataset").addEventListener("submit", (e) => upload(e).catch((err) => say(err.message, true)));
}
