"""The confidence and the failure flags of the option :func:`bodycorr.pipeline.correspond` chose."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fitting.quality import STRETCH_RATIO

from .limbs import crossed_limbs
from .partial import TIPS

if TYPE_CHECKING:
    from .pipeline import OptionOutcome, PipelineOptions

#: Confidence: full at this many mirror margins between the choice and its best rival facing another way;
#: without any rival fitted, or with a shape distance above ``flag_distance``, at most these.
CONFIDENT_MARGINS, UNKNOWN_CONFIDENCE, BAD_FIT_CONFIDENCE = 4.0, 0.5, 0.1


def assess(outcomes: list[OptionOutcome], chosen: int, opts: PipelineOptions) -> tuple[float, list[str]]:
    """Confidence in [0, 1] and failure flags of the chosen option."""
    best = outcomes[chosen]
    flags = []
    if not np.isfinite(best.shape_distance) or best.shape_distance > opts.flag_distance:
        flags.append(f"large shape distance ({1000 * best.shape_distance:.1f} mm > "
                     f"{1000 * opts.flag_distance:.0f} mm): "
                     "the fit is likely wrong or the scan is not a whole human body")
    if best.posture is not None and crossed_limbs(np.asarray(best.posture.joints)):
        flags.append("the fitted posture crosses a pair of limbs (likely swapped left/right landmark labels)")
    if np.isfinite(best.surface_distance) and best.surface_distance > opts.flag_surface_distance:
        flags.append(f"large surface distance ({1000 * best.surface_distance:.1f} mm > "
                     f"{1000 * opts.flag_surface_distance:.0f} mm): the fit does not follow the scan")
    q = best.quality or {}
    if q.get("collapsed_faces", 0.0) > opts.flag_collapsed:
        flags.append(f"{100 * q['collapsed_faces']:.1f}% of the fitted faces collapsed")
    if q.get("flipped_faces", 0.0) > opts.flag_flipped:
        flags.append(f"{100 * q['flipped_faces']:.1f}% of the fitted faces flipped")
    if q.get("stretched_edges", 0.0) > opts.flag_stretched:
        flags.append(f"torn fit: {100 * q['stretched_edges']:.1f}% of the fitted edges stretched over "
                     f"{STRETCH_RATIO:g} times (the scan may join body parts that touch, or the landmarks are wrong)")
    active = list(getattr(best.posture, "active_constraints", ()) or ())
    if best.posture_shape is not None:
        active += [a for a in best.posture_shape.active_constraints
                   if a not in active and not a.startswith("shape_bound")]
    for name in active:
        flags.append(f"posture limit active: {name}")
    no_data = 0.0 if best.no_data is None else float(np.mean(best.no_data))
    if no_data > opts.flag_no_data or set(best.missing) & set(TIPS):
        lost = f"; landmarks missing: {', '.join(best.missing)}" if best.missing else ""
        flags.append(f"partial scan: no data under {100 * no_data:.1f}% of the template{lost}")
    # The runner-up that faces another way (a front/back or left/right confusion), compared after the
    # posture-and-shape stage, which every surviving option had.
    others = [o for o in outcomes if o.index != chosen and np.isfinite(o.screen_distance)
              and np.dot(o.facing, best.facing) < 0.0]
    if others:
        rival = min(others, key=lambda o: o.screen_distance)
        margin = (rival.screen_distance - best.screen_distance) / max(best.screen_distance, 1e-9)
        confidence = float(np.clip(margin / (CONFIDENT_MARGINS * opts.mirror_margin), 0.0, 1.0))
        if margin < opts.mirror_margin:
            flags.append(f"ambiguous orientation: option {rival.index} facing the other way fits almost as well "
                         f"({1000 * rival.screen_distance:.1f} vs {1000 * best.screen_distance:.1f} mm)")
    else:
        # Every differently-facing option was pruned after posture fitting: a clear choice.
        pruned_rivals = [o for o in outcomes if o.index != chosen and np.dot(o.facing, best.facing) < 0.0]
        confidence = 1.0 if pruned_rivals else UNKNOWN_CONFIDENCE
    if best.shape_distance > opts.flag_distance:
        confidence = min(confidence, BAD_FIT_CONFIDENCE)
    return confidence, flags


__all__ = ["assess", "CONFIDENT_MARGINS", "UNKNOWN_CONFIDENCE", "BAD_FIT_CONFIDENCE"]
