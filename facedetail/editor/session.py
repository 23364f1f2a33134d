"""The edit state of one editor (thesis 4.3.1): the control points, undo/redo, the last synthesis.

The control points are the markers of the capture, M of them. The user moves one at a time; the
server keeps it inside the prototypes' range (4.3.1: "each control point can only be moved in
the range of constraint", :class:`facedetail.synthesis.editing.PrototypeRange`) by synthesising
with clamping on and taking the clamped position back as the point's new position, so that the
page's handle snaps to it. Every state is thus an edit that ``facedetail synthesize --markers``
reproduces: :meth:`EditSession.edit` is that edit.json, and :meth:`EditSession.export` writes
what the command writes for it, byte for byte (a cold synthesis, as the command's).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from facedetail.commands.synthesize import load_edit, positions_from_json
from facedetail.errors import InputError
from facedetail.formats.atomic import write_json
from facedetail.synthesis.synthesizer import Synthesis, Synthesizer


@dataclass
class Step:
    """What one state change did. result : the synthesis of the new state; clamped : the 4.3.1
    report of the markers moved back into the range (dicts marker, requested, clamped,
    distance_mm); note : a line for the page ("nothing to undo")."""

    result: Synthesis
    clamped: list = field(default_factory=list)
    note: str = ""


class EditSession:
    """synth : the warm Synthesizer; capture, recon : what it was built from (for export).

    positions : (M, 3) float64 mm, the control points, each inside its range; undo/redo keep
    up to ``history`` earlier states. A drag sends many moves with one ``group``: they make one
    undo step."""

    def __init__(self, synth: Synthesizer, capture=None, recon=None, *, history: int = 500):
        self.synth, self.capture, self.recon = synth, capture, recon
        self.ids: list[str] = list(synth.p.marker_ids)
        self.neutral = np.array(synth.p.neutral_markers, np.float64)
        self.history = int(history)
        self._undo: list[np.ndarray] = []
        self._redo: list[np.ndarray] = []
        self._group = None
        self.positions = self.neutral.copy()
        self.result = self._synthesize(self.positions)[0]

    # -- synthesis ------------------------------------------------------------------------------
    def _synthesize(self, target: np.ndarray) -> tuple[Synthesis, np.ndarray]:
        """Synthesise with clamping (4.3.1) -> (result, the control points after clamping)."""
        result = self.synth.synthesize(target)
        clamped = np.array(target, np.float64)
        for c in result.clamping:
            clamped[self.ids.index(c["marker"])] = c["clamped"]
        return result, clamped

    def _apply(self, target: np.ndarray, *, record: bool, group=None) -> Step:
        result, clamped = self._synthesize(target)
        if record and not (group is not None and group == self._group):
            self._undo.append(self.positions)
            del self._undo[:-self.history]
            self._redo.clear()
        self._group = group
        self.positions, self.result = clamped, result
        return Step(result, result.clamping)

    # -- edits ----------------------------------------------------------------------------------
    def move(self, marker, position, group=None) -> Step:
        """Move one control point to ``position`` [x, y, z] mm (clamped into its range). An
        unknown id or a non-finite position is an InputError and changes nothing."""
        if not isinstance(marker, str):
            raise InputError(None, "marker", f"expected a marker id, got {marker!r}")
        target = positions_from_json({marker: position}, self.ids, self.positions, "move")
        return self._apply(target, record=True, group=group)

    def set_all(self, positions: np.ndarray) -> Step:
        """Every control point at once (reset, snap, load), as one undo step."""
        return self._apply(np.array(positions, np.float64), record=True)

    def reset(self) -> Step:
        """Back to the neutral expression."""
        return self.set_all(self.neutral)

    def snap(self, prototype) -> Step:
        """Every control point where prototype ``prototype`` (a name) has its marker."""
        names = self.synth.p.names
        if prototype not in names:
            raise InputError(None, "prototype", f"unknown prototype {prototype!r}; expected one "
                                                f"of {', '.join(names)}")
        return self.set_all(self.synth.p.markers[names.index(prototype)])

    def current(self) -> Step:
        """The state as it is (to show it again after playing a sequence)."""
        return Step(self.result)

    def undo(self) -> Step:
        return self._travel(self._undo, self._redo, "undo")

    def redo(self) -> Step:
        return self._travel(self._redo, self._undo, "redo")

    def _travel(self, source, dest, what) -> Step:
        self._group = None
        if not source:
            return Step(self.result, note=f"nothing to {what}")
        dest.append(self.positions)
        self.positions = source.pop()
        self.result = self._synthesize(self.positions)[0]
        return Step(self.result)

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    # -- files ----------------------------------------------------------------------------------
    def edit(self) -> dict:
        """The edit.json of this state: {marker id: [x, y, z] mm} for the points not at the
        neutral (``facedetail synthesize --markers`` puts the others there)."""
        moved = np.any(self.positions != self.neutral, axis=1)
        return {m: self.positions[k].tolist() for k, m in enumerate(self.ids) if moved[k]}

    def save(self, path: Path) -> None:
        """Write the edit.json (atomically)."""
        write_json(path, self.edit())

    def load(self, path: Path) -> Step:
        """Read an edit.json as ``facedetail synthesize --markers`` does (one undo step)."""
        return self.set_all(load_edit(str(path), self.ids, self.neutral))

    def export(self, out: Path) -> Synthesis:
        """Write what ``facedetail synthesize --markers EDIT --out OUT`` writes for this state's
        edit, byte for byte: the edit read back as the command reads it, a cold synthesis (no
        warm start from earlier edits, as in a fresh process), the same writer."""
        from facedetail.formats.synthesis_io import write_synthesis

        target = positions_from_json(json.loads(json.dumps(self.edit())), self.ids,
                                     self.neutral, "export")
        warm = self.synth._last              # the QP warm start of interactive editing
        self.synth._last = None
        try:
            result = self.synth.synthesize(target)
            write_synthesis(out, self.synth, result, self.recon, self.capture, requested=target)
        finally:
            self.synth._last = warm
        return result
