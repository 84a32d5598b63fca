"""tiltlab.reports: analysis of run folders (analysis/) and the documents and figures rendered from it (render/)."""
