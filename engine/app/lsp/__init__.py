"""`tiltlab lsp`: a Language Server Protocol server for procedure and station files (docs/editors.md)."""
