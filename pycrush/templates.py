"""LAMMPS input templates with ``${name}`` placeholders.

Templates are plain LAMMPS input fragments in ``templates/`` (or a user folder named by
``[run].templates``). Rendering is strict both ways: a placeholder without a value and a
value that no rendered template uses are both errors naming the variable, so a typo in a
user's template can never silently fall back to a default.

A rendered input remembers, for every line, the template file and line it came from, so an
engine error names ``walls.lmp:22`` and not only the LAMMPS command.

LAMMPS' own ``${var}`` references to LAMMPS variables cannot be used in templates; use
``v_name`` in LAMMPS commands instead (equal-style references), which is what LAMMPS
recommends for run-time values anyway. ``$$`` writes a literal ``$``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

PLACEHOLDER = re.compile(r"\$(?:\$|\{([A-Za-z_][A-Za-z0-9_]*)\})")
DEFAULT_DIR = Path(__file__).resolve().parent.parent / "templates"


class TemplateError(ValueError):
    """A template is missing, or a placeholder/value does not match."""


@dataclass
class RenderedInput:
    """Rendered templates: ``lines[k] = (template path, line number, text)``."""
    lines: list[tuple[str, int, str]] = field(default_factory=list)

    @property
    def text(self) -> str:
        return "\n".join(t for _, _, t in self.lines)

    def commands(self):
        """(where, command) of every line that is a command (not blank, not a comment)."""
        for path, n, text in self.lines:
            stripped = text.strip()
            if stripped and not stripped.startswith("#"):
                yield f"{path}:{n}", stripped

    def __add__(self, other: "RenderedInput") -> "RenderedInput":
        return RenderedInput(self.lines + other.lines)

    def __contains__(self, text: str) -> bool:
        return text in self.text


def template_dir(user_dir: str | Path | None = None) -> Path:
    d = Path(user_dir) if user_dir else DEFAULT_DIR
    if not d.is_dir():
        raise TemplateError(f"[run].templates = {str(d)!r}: not a folder of LAMMPS templates")
    return d


def placeholders(text: str) -> set[str]:
    """Names of all ``${name}`` placeholders in a template text."""
    return {m.group(1) for m in PLACEHOLDER.finditer(text) if m.group(1)}


def _format(value) -> str:
    if isinstance(value, float):   # numpy floats too (their repr names the type)
        return repr(float(value))  # shortest exact round-trip, e.g. 7.8e9
    return str(value)


def substitute(text: str, values: Mapping[str, object], name: str = "<template>") -> str:
    def repl(m: re.Match) -> str:
        key = m.group(1)
        if key is None:
            return "$"
        if key not in values:
            raise TemplateError(f"template {name}: placeholder ${{{key}}} has no value "
                                f"(values given: {', '.join(sorted(values)) or 'none'})")
        return _format(values[key])
    return PLACEHOLDER.sub(repl, text)


def render(names: list[str], values: Mapping[str, object],
           folder: str | Path | None = None) -> RenderedInput:
    """Render the templates ``names`` (file stems, e.g. ``"contact"``) in order.

    Raises :class:`TemplateError` if a template is missing, a placeholder has no value,
    or a value is used by none of the templates.
    """
    d = template_dir(folder)
    out = RenderedInput()
    used: set[str] = set()
    for n in names:
        path = d / f"{n}.lmp"
        if not path.is_file():
            raise TemplateError(f"template {n}.lmp not found in {d}")
        text = path.read_text()
        used |= placeholders(text)
        label = f"{n}.lmp" if d == DEFAULT_DIR else str(path)
        out.lines.append((label, 0, f"# ---- {n}.lmp ----"))
        for k, line in enumerate(text.splitlines(), 1):
            out.lines.append((label, k, substitute(line, values, f"{n}.lmp:{k}")))
    unused = sorted(set(values) - used)
    if unused:
        raise TemplateError(f"value {unused[0]!r} is used by no template of {', '.join(names)} "
                            f"(unused: {', '.join(unused)})")
    return out
