// Small pieces every dashboard screen uses: the status toast, table cells, row buttons, meters.

export const $ = (id) => document.getElementById(id);

export function say(message, isError = false) {
  $("status").textContent = message;
  $("status").classList.toggle("error", isError);
}

export function cells(row, values) {
  for (const v of values) {
    const td = document.createElement("td");
    if (v instanceof Node) td.append(v);
    else td.textContent = String(v);
    row.append(td);
  }
  return row;
}

// A row's action button: its visible text, the label screen readers and tests find it by, and
// what it does (an error shows in the status line).
export function rowButton(text, label, action) {
  const button = Object.assign(document.createElement("button"), { type: "button", textContent: text });
  button.setAttribute("aria-label", label);
  button.addEventListener("click", () => Promise.resolve().then(action).catch((err) => say(err.message, true)));
  return button;
}

export function coverageBar(fraction) {
  const meter = document.createElement("meter");
  meter.min = 0;
  meter.max = 1;
  meter.value = fraction;
  const span = document.createElement("span");
  span.className = "coverage";
  span.append(meter, ` ${(100 * fraction).toFixed(1)}%`);
  return span;
}

// Save a fetched file under ``name`` (a download the browser shows), then say so.
export async function saveAs(response, name) {
  const url = URL.createObjectURL(await response.blob());
  const a = Object.assign(document.createElement("a"), { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
  say(`Saved ${name}.`);
}

export const fmt = (x, digits = 2) => (x === null || x === undefined ? "-" : Number(x).toFixed(digits));

// A select's options (value, text), keeping the first (a "none") if asked and the chosen value.
export function fillSelect(select, options, keepFirst = false) {
  const chosen = select.value;
  const first = keepFirst ? [select.options[0]] : [];
  select.replaceChildren(
    ...first,
    ...options.map(([value, text]) => Object.assign(document.createElement("option"), { value, textContent: text })),
  );
  if ([...select.options].some((o) => o.value === chosen)) select.value = chosen;
}

// The annotators of a table's rows as a filter select's options, after its first ("everyone").
export function fillAnnotators(select, rows) {
  fillSelect(select, [...new Map(rows.map((r) => [String(r.annotator_id), r.annotator])).entries()], true);
}
