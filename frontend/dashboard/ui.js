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
