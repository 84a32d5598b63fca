"""The part of the ACUTROL command language (ACL) tiltlab speaks, as a command tree with two dialects.

A message is one line of commands separated by ';'. A command is a header (mnemonics joined by ':')
with an optional '?' and an optional argument list after a space (`:Demand:Position 1,10.5`). A
mnemonic may be written in full or shortened to any leading part of its name (`:Dem:Pos`, `:D:P`);
where a short form fits two siblings, the one listed first below wins (`:D:P` is Position, `:R:V`
Vector), and a sibling reached only by a longer form is still reached by it (`:D:D`, `:D:Delta`).
Case does not matter. A header that starts with ':' starts at the root; one that does not continues
in the subsystem of the previous command of the message (`:Mode:Position 1;Rate 2`).

`acl3000` is the ACUTROL3000 language; `act2000` the subset an ACT2000 controller understands (the
commands the ACUTROL3000 keeps for compatibility): no '*' common commands, no Deltaposition, no
Mode Off, no limit or demand queries, and the Read commands answer without '?'. Facts from the ACL
programming manual (TM-8004); where it is silent the choices are docs/decisions.md's ("ACUTROL").
"""

from __future__ import annotations

from dataclasses import dataclass, field

DIALECTS = ("acl3000", "act2000")

# Error codes of the reply prefix and of the error queue. The manual leaves them "TBD"; these are
# tiltlab's (docs/decisions.md) and the emulator's, and a lab's transcript may show others: the
# driver reports any non-zero code with its text and never interprets an unknown one as success.
E_COMMAND = 100  # unknown header, bad syntax
E_DIALECT = 101  # a header this dialect does not have
E_RANGE = 200  # PARAMETER OUT OF RANGE: bad axis, mode or number
E_MISSING = 201  # too few arguments
E_INTERLOCK = 300  # motion demanded on an axis whose interlock is not closed
E_MODE = 301  # a demand the axis's current mode does not take
E_RATE_NOT_ZERO = 302  # a mode change out of rate mode while the rate demand is not zero
E_LIMIT = 303  # a demand beyond the axis's limits
ERROR_TEXT = {
    E_COMMAND: "command error", E_DIALECT: "not in this dialect", E_RANGE: "parameter out of range",
    E_MISSING: "missing parameter", E_INTERLOCK: "interlock not closed", E_MODE: "wrong servo mode",
    E_RATE_NOT_ZERO: "rate demand not zero", E_LIMIT: "beyond limit",
}


class AclError(Exception):
    def __init__(self, code: int, detail: str):
        super().__init__(f"{ERROR_TEXT.get(code, 'error')}: {detail}")
        self.code = code
        self.detail = detail


@dataclass
class Node:
    name: str  # the long mnemonic, e.g. "Position"
    aliases: tuple[str, ...] = ()  # other long spellings (ACT2000's "HiPosition" beside "HighPosition")
    children: list["Node"] = field(default_factory=list)
    command: bool = False  # may be sent as a command
    query: bool = False  # may be sent as a query ('?')
    dialects: tuple[str, ...] = DIALECTS  # where this node exists as command or query
    query_dialects: tuple[str, ...] = ("acl3000",)  # where its '?' form exists
    bare_query: bool = False  # answers without '?' too (the Read commands; the only form on an ACT2000)
    command_dialects: tuple[str, ...] | None = None  # where the command form exists, if not everywhere

    def child(self, mnemonic: str, dialect: str) -> "Node | None":
        m = mnemonic.lower()
        for c in self.children:  # exact names and aliases first, then leading parts in list order
            if m in (c.name.lower(), *(a.lower() for a in c.aliases)):
                return c
        for c in self.children:  # a short form means what it means in the dialect (ACT2000 `:M:R` is RRate)
            if dialect in c.dialects and any(n.lower().startswith(m) for n in (c.name, *c.aliases)):
                return c
        return None


def _n(name, *children, aliases=(), command=False, query=False, dialects=DIALECTS,
       query_dialects=("acl3000",), bare_query=False, command_dialects=None) -> Node:
    return Node(name, tuple(aliases), list(children), command, query, tuple(dialects), tuple(query_dialects),
                bare_query, command_dialects)


_ALL = DIALECTS
_3000 = ("acl3000",)

ROOT = _n(
    "",
    _n("Demand",
       _n("Position", command=True, query=True),
       _n("Rate", command=True, query=True),
       _n("Acceleration", command=True, query=True),
       _n("Deltaposition", command=True, query=True, dialects=_3000)),
    _n("Interlock",
       _n("Close", command=True),
       _n("Open", command=True),
       _n("Reset", command=True),
       query=True),  # `:Interlock? n`: Close | Open | Fault (an ACUTROL3000 query); no command form
    _n("Limit",
       _n("Rate", command=True, query=True),
       _n("Acceleration", command=True, query=True),
       _n("HighPosition", aliases=("HiPosition", "HPOS"), command=True, query=True),
       _n("LowPosition", aliases=("LoPosition", "LPOS"), command=True, query=True),
       _n("Vtrip", aliases=("VelocityTrip",), command=True, query=True)),
    _n("Mode",
       _n("Position", command=True),
       _n("Rate", command=True, dialects=_3000),  # ACT2000's relative rate mode is RRate
       _n("RRate", command=True),
       _n("ARate", command=True),
       _n("Off", command=True, dialects=_3000),
       command=True, query=True, command_dialects=_3000),  # `:Mode n,MODE`, `:Mode? n`: ACUTROL3000's
    _n("Query", _n("Error", query=True, dialects=_3000), dialects=_3000),
    _n("Read",
       _n("Position", query=True, bare_query=True),
       _n("Rate", query=True, bare_query=True),
       _n("Acceleration", query=True, bare_query=True)),
    _n("Status",
       _n("CSR", query=True, dialects=_3000),
       _n("STB", query=True, dialects=_3000),
       _n("MSG", query=True, dialects=_3000),
       _n("ECP", command=True)),  # ACT2000's status word: a command that answers
)

# The common commands of IEEE 488.2 the ACUTROL3000 has and tiltlab uses (none on an ACT2000).
COMMON = {"*CLS": False, "*RST": False, "*IDN?": True, "*STB?": True, "*ESR?": True}

# Nodes whose command answers (ACT2000 style: `:Status:ECP n,w` and the Read commands without '?').
ANSWERING = {("Status", "ECP")}


@dataclass(frozen=True)
class Command:
    path: tuple[str, ...]  # long names from the root, e.g. ("Demand", "Position"); ("*IDN?",) for common
    query: bool
    args: tuple[str, ...]
    text: str  # as written

    @property
    def answers(self) -> bool:
        return self.query or self.path in ANSWERING or (len(self.path) == 2 and self.path[0] == "Read")


def parse_message(message: str, dialect: str) -> list[Command]:
    """The commands of one message, or AclError for the first that is not ACL of `dialect`."""
    if dialect not in DIALECTS:
        raise ValueError(f"unknown dialect {dialect!r}")
    out: list[Command] = []
    where = ROOT  # the subsystem a header without a leading ':' continues in
    for raw in message.strip().split(";"):
        text = raw.strip()
        if not text:
            raise AclError(E_COMMAND, f"empty command in {message.strip()!r}")
        header, sep, rest = text.partition(" ")
        if header.startswith("*"):
            name = header.upper()
            if name not in COMMON:
                raise AclError(E_COMMAND, f"unknown common command {header!r}")
            if dialect == "act2000":
                raise AclError(E_DIALECT, f"{header} (an ACT2000 has no common commands)")
            out.append(Command((name,), name.endswith("?"), _args(rest), text))
            where = ROOT
            continue
        if "," in header and not sep:
            raise AclError(E_COMMAND, f"{text!r}: a comma before the arguments (a space separates them)")
        query = header.endswith("?")
        h = header[:-1] if query else header
        if h.startswith(":"):
            node, h = ROOT, h[1:]
        else:
            node = where
        if not h:
            raise AclError(E_COMMAND, f"{text!r}: no header")
        path: list[Node] = []
        for mnemonic in h.split(":"):
            if not mnemonic:
                raise AclError(E_COMMAND, f"{text!r}: empty mnemonic")
            nxt = node.child(mnemonic, dialect)
            if nxt is None:
                raise AclError(E_COMMAND, f"{text!r}: no {mnemonic!r} under :{':'.join(p.name for p in path) or 'root'}"
                               if path or node is ROOT else f"{text!r}: no {mnemonic!r} in this subsystem")
            path.append(nxt)
            node = nxt
        if node is not path[-1]:
            raise AclError(E_COMMAND, f"{text!r}: no header")
        full = tuple(p.name for p in _full_path(where if not header.startswith(":") else ROOT, path))
        leaf = path[-1]
        if any(dialect not in p.dialects for p in path):
            raise AclError(E_DIALECT, f"{text!r} (:{':'.join(full)} is not {dialect})")
        if query:
            if not leaf.query or dialect not in leaf.query_dialects:
                raise AclError(E_DIALECT if leaf.query else E_COMMAND, f"{text!r}: :{':'.join(full)} has no query"
                               + (f" in {dialect}" if leaf.query else ""))
        elif leaf.bare_query:
            pass  # a Read without '?'
        elif not leaf.command:
            raise AclError(E_COMMAND, f"{text!r}: :{':'.join(full)} is not a command")
        elif leaf.command_dialects is not None and dialect not in leaf.command_dialects:
            raise AclError(E_DIALECT, f"{text!r}: the command :{':'.join(full)} is not {dialect}")
        out.append(Command(full, query, _args(rest), text))
        # The next header without ':' continues where this one's last mnemonic hangs.
        where = _node_at(full[:-1])
    return out


def _full_path(start: Node, path: list[Node]) -> list[Node]:
    return _nodes_to(start) + path


def _nodes_to(target: Node) -> list[Node]:
    if target is ROOT:
        return []
    for c in ROOT.children:
        if c is target:
            return [c]
    raise AssertionError("the subsystem is one level below the root")


def _node_at(path: tuple[str, ...]) -> Node:
    node = ROOT
    for name in path:
        node = next(c for c in node.children if c.name == name)
    return node


def _args(rest: str) -> tuple[str, ...]:
    rest = rest.strip()
    return tuple(a.strip() for a in rest.split(",")) if rest else ()


def format_number(x: float) -> str:
    """A decimal argument as ACL takes it (NRf), with the precision the encoders resolve."""
    return f"{x:.7f}"
