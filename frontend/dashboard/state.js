// What the screens share: the datasets and experiments last read.

export const seen = { datasets: [], experiments: [] };

// Datasets a campaign or a job may use: not those a background import is still writing.
export const readyDatasets = () => seen.datasets.filter((d) => d.status !== "importing");

// The whole dashboard's refresh (dashboard.js sets it), for a screen that changed something.
export const hooks = { refresh: async () => {} };
