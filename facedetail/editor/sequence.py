"""Playing a marker sequence in the editor (motion capture, the thesis's future work).

The sequence is what ``facedetail synthesize --sequence`` reads ((F, M, 3) mm, loaded with its
:func:`~facedetail.commands.synthesize.load_sequence`). Frame t is synthesised as that command
does (:func:`facedetail.formats.synthesis_io.synthesize_sequence`): clamped into the range
(4.3.1), its 4.1 weights pulled towards frame t-1's by the temporal term, or not (temporal 0:
frame by frame), so the page can show the jitter the term removes. On loading, both chains of
weights are solved once (the QPs only, no maps): frame t then needs frame t-1's weights only,
so any frame can be shown in any order, and each chain's jitter
(:func:`facedetail.synthesis.temporal.weight_jitter`) is known.
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError
from facedetail.synthesis.synthesizer import Synthesis, Synthesizer
from facedetail.synthesis.temporal import weight_jitter


class SequencePlayer:
    """frames : (F, M, 3) float64 mm; temporal : the weight of the temporal term when it is on."""

    def __init__(self, synth: Synthesizer, frames: np.ndarray, temporal: float):
        self.synth = synth
        self.frames = np.asarray(frames, np.float64)
        self.temporal = float(temporal)
        self.chains = {on: self._chain(self.temporal if on else 0.0) for on in (True, False)}
        F = len(self.frames)
        self.jitter = {on: weight_jitter(W.reshape(F, -1)) for on, W in self.chains.items()}

    def _chain(self, temporal: float) -> np.ndarray:
        """(F, R, m) weights frame after frame, each pulled towards the previous one."""
        out, prev = [], None
        for f in self.frames:
            clamped, _ = self.synth.range.clamp(f)
            kw = {} if prev is None else {"w_prev": prev, "temporal": temporal}
            prev = self.synth.weights(clamped, degradations=[], **kw)
            out.append(prev)
        return np.stack(out)

    def __len__(self) -> int:
        return len(self.frames)

    def frame(self, index, temporal_on: bool) -> Synthesis:
        """Synthesise frame ``index`` with (or without) the temporal term."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(self):
            raise InputError(None, "frame", f"expected a frame index in [0, {len(self)}), "
                                            f"got {index!r}")
        if index == 0:
            return self.synth.synthesize(self.frames[0])
        w_prev = self.chains[bool(temporal_on)][index - 1]
        return self.synth.synthesize(self.frames[index], w_prev=w_prev,
                                     temporal=self.temporal if temporal_on else 0.0)
