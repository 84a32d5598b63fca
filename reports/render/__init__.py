"""tiltlab.reports.render: documents and figures rendered from the analysis: report.md, report.html, plots, exports."""
