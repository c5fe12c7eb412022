// The dashboard's sections as views: the address bar's fragment names the one shown (#jobs), so a
// reload or a shared link opens the same view, and Back goes to the one before.

export const VIEWS = ["campaigns", "people", "labels", "datasets", "jobs", "experiments"];

export function currentView() {
  const wanted = location.hash.slice(1);
  return VIEWS.includes(wanted) ? wanted : "campaigns";
}

export function showView() {
  const view = currentView();
  for (const part of document.querySelectorAll("[data-view]")) part.hidden = part.dataset.view !== view;
  for (const link of document.querySelectorAll("nav.views a")) {
    if (link.getAttribute("href") === `#${view}`) link.setAttribute("aria-current", "page");
    else link.removeAttribute("aria-current");
  }
  document.title = `phirl · ${view}`;
}

export function wireViews() {
  window.addEventListener("hashchange", showView);
  showView();
}
