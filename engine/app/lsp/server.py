"""The wiring of `tiltlab lsp`: pygls's server over stdio, the document events to the check scheduler,
the checks' diagnostics out to the editor, and the requests to hover, completion, definition and the
code actions. Nothing here judges a file: engine/app/lsp/analysis.py runs the CLI's own check."""

from __future__ import annotations

import dataclasses

from lsprotocol import types as lsp
from pygls.capabilities import ServerCapabilitiesBuilder
from pygls.lsp.server import LanguageServer
from pygls.uris import to_fs_path

from tiltlab.engine import __version__
from tiltlab.engine.app.lsp import (
    code_actions,
    completion,
    definition,
    hover,
    positions,
)
from tiltlab.engine.app.lsp.analysis import Analysis, analyse
from tiltlab.engine.app.lsp.diagnostics import by_file
from tiltlab.engine.app.lsp.scheduler import CheckScheduler


class TiltlabServer(LanguageServer):
    def __init__(self):
        super().__init__("tiltlab", __version__, text_document_sync_kind=lsp.TextDocumentSyncKind.Full)
        self.analyses: dict[str, Analysis] = {}  # uri -> the last check published
        self.parsed: dict[str, Analysis] = {}  # uri -> the last check whose procedure parsed (completion)
        self.others: dict[str, set[str]] = {}  # uri -> the other files its last check published to
        self.scheduler = CheckScheduler(self._run, self._publish)

    def _run(self, uri: str, payload, cancelled) -> Analysis:
        text, version = payload
        return analyse(to_fs_path(uri), text, version, cancelled)

    def _publish(self, uri: str, a: Analysis) -> None:
        self.analyses[uri] = a
        if a.proc is not None or a.kind == "station":
            self.parsed[uri] = a
        out = by_file(a.diagnostics, a.path, a.lines, uri)  # the client's uri: its spelling, not ours
        own = out.pop(uri)
        stale = self.others.get(uri, set()) - set(out)
        for other in stale:  # a file the last check found wrong and this one does not
            self.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(other, []))
        for other, diags in out.items():
            self.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(other, diags))
        self.others[uri] = set(out)
        # the document's own last, so that a client knows the check's publication is complete
        self.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(uri, own, version=a.version))

    def check(self, uri: str, *, now: bool = False) -> None:
        doc = self.workspace.get_text_document(uri)
        self.scheduler.submit(uri, (doc.source, doc.version), now=now)

    def current(self, uri: str) -> Analysis | None:
        """The last check, with the lines of the text as it is now (the cursor's context)."""
        a = self.analyses.get(uri)
        if a is None:
            return None
        lines = self.workspace.get_text_document(uri).source.splitlines()
        if a.proc is None and uri in self.parsed:
            a = dataclasses.replace(a, proc=self.parsed[uri].proc, station=self.parsed[uri].station)
        return dataclasses.replace(a, lines=lines)


server = TiltlabServer()


@server.feature(lsp.INITIALIZE)
def on_initialize(ls: TiltlabServer, params: lsp.InitializeParams) -> None:
    # the encoding pygls agrees with the client (its own choice, from the same capabilities)
    chosen = ServerCapabilitiesBuilder.choose_position_encoding(params.capabilities)
    positions.set_encoding(getattr(chosen, "value", chosen))


@server.feature(lsp.TEXT_DOCUMENT_DID_OPEN)
def did_open(ls: TiltlabServer, params: lsp.DidOpenTextDocumentParams) -> None:
    ls.check(params.text_document.uri, now=True)


@server.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
def did_change(ls: TiltlabServer, params: lsp.DidChangeTextDocumentParams) -> None:
    ls.check(params.text_document.uri)


@server.feature(lsp.TEXT_DOCUMENT_DID_SAVE)
def did_save(ls: TiltlabServer, params: lsp.DidSaveTextDocumentParams) -> None:
    uri = params.text_document.uri
    ls.check(uri, now=True)
    a = ls.analyses.get(uri)
    if a is not None and a.kind == "station":  # the procedures open on it are checked on its saved text
        for other, b in list(ls.analyses.items()):
            if other != uri and b.kind == "procedure":
                ls.check(other, now=True)


@server.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
def did_close(ls: TiltlabServer, params: lsp.DidCloseTextDocumentParams) -> None:
    uri = params.text_document.uri
    ls.scheduler.cancel(uri)
    ls.analyses.pop(uri, None)
    ls.parsed.pop(uri, None)
    for other in ls.others.pop(uri, set()) | {uri}:
        ls.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(other, []))


@server.feature(lsp.TEXT_DOCUMENT_HOVER)
def on_hover(ls: TiltlabServer, params: lsp.HoverParams) -> lsp.Hover | None:
    a = ls.analyses.get(params.text_document.uri)
    return hover.hover(a, params.position) if a is not None else None


@server.feature(lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=["$", " ", "[", "."]))
def on_completion(ls: TiltlabServer, params: lsp.CompletionParams) -> lsp.CompletionList:
    a = ls.current(params.text_document.uri)
    items = completion.complete(a, params.position) if a is not None else []
    return lsp.CompletionList(is_incomplete=False, items=items)


@server.feature(lsp.TEXT_DOCUMENT_DEFINITION)
def on_definition(ls: TiltlabServer, params: lsp.DefinitionParams) -> lsp.Location | None:
    a = ls.current(params.text_document.uri)
    return definition.definition(a, params.position, params.text_document.uri) if a is not None else None


@server.feature(lsp.TEXT_DOCUMENT_CODE_ACTION,
                lsp.CodeActionOptions(code_action_kinds=[lsp.CodeActionKind.QuickFix]))
def on_code_action(ls: TiltlabServer, params: lsp.CodeActionParams) -> list[lsp.CodeAction]:
    uri = params.text_document.uri
    lines = ls.workspace.get_text_document(uri).source.splitlines()
    return code_actions.actions(uri, lines, params.context.diagnostics)


def serve() -> None:
    try:
        server.start_io()
    finally:
        server.scheduler.close()
