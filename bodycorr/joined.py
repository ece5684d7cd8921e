"""Body parts a point cloud's surface joined, cut off when the landmark model cannot read the body.

Where two body parts touch closer than the points' spacing (palms pressed together, fingers
interlaced), the surface reconstructed from the points joins them into one
(:mod:`data_schema.reconstruct`), and where :func:`data_schema.reconstruct.separate_contacts` cannot cut
them apart without cutting them off, they stay joined. Two hands joined make the arms one loop, and
the landmark model, whose features are a body's geodesics, then reads no body at all: on FAUST pose 6
its best option scores below zero (the head put on an arm 41-44 cm from the truth), where every body
it reads scores over 240. Cut off, the hands are missing from a body the model reads again (scores
over 330, the other landmarks within a few centimetres), and the fit treats the arms as cut at the
wrists (:func:`bodycorr.partial.cut_arm_targets`: the template's hands have no data and their targets
go on along the forearms).

So when the best option of a reconstructed scan scores under :data:`UNREAD_SCORE`, the surface around
each group of points the reconstruction found joined (``Scan.meta["joined"]``, the largest first) is cut
away at each of :data:`JOINED_CUT_CELLS`, and the first cut whose best option scores at least
:data:`READ_SCORE` is kept (:func:`data_schema.scan.cut_away`; the report says what was cut). A scan no
cut makes readable (or one without such groups) is left as it was, with a warning (a flag of the
result). The score judged is :func:`lmnet.model.readability`, the best unfloored one: the ranking
counts each landmark's descriptor term at least ``lmnet.model.DESC_MIN``, which lifts a body the
model cannot read as much as one with a single odd landmark. Each try costs one landmark
prediction (4-6 s for a 10k-point body; at most 2 groups x 3 cuts), and only scans the model could
not read pay it.
"""
from __future__ import annotations

import logging
from dataclasses import replace

from lmnet.model import readability

from . import partial

log = logging.getLogger(__name__)

#: A best option scoring below this is a body the landmark model could not read (FAUST point clouds:
#: the 85 of 100 it read scored 241-381, the 15 it could not -644 to -47, noisy and not; SCAPE's bodies,
#: which it reads less well as meshes too but reads, 67-145; benchmarks/RESULTS.md).
UNREAD_SCORE = 0.0
#: ... and a cut is kept when its best option scores at least this: as the bodies it reads.
READ_SCORE = 240.0
#: The cuts tried around a group of joined points, in reconstruction cells (7 mm on a 1.8 m body), the
#: narrowest first: FAUST pose 6's hands were read again after cuts of 5 (three bodies) and 12 cells.
JOINED_CUT_CELLS = (5.0, 8.0, 12.0)


def read_joined(model, scan) -> tuple:
    """The landmark options of ``scan`` (:func:`bodycorr.partial.landmark_options`), with parts its
    surface joined cut off when that is what makes the body readable.

    Parameters
    ----------
    model : the landmark model (``lmnet.LandmarkModel``).
    scan : :class:`data_schema.scan.Scan`.

    Returns
    -------
    (scan, options) : the scan the options were predicted on (``scan`` itself, or
    :func:`data_schema.scan.cut_away` of it) and its options, best first.
    """
    from data_schema.scan import cut_away

    options = partial.landmark_options(model, scan)
    if not options:
        return scan, options
    score = readability(options)
    if score >= UNREAD_SCORE or not scan.meta.get("reconstructed") or scan.meta.get("single_view"):
        return scan, options
    groups = scan.meta.get("joined", ())
    cell = float(scan.meta.get("cell", 0.0))
    for k, group in enumerate(groups):
        for cells in JOINED_CUT_CELLS:
            note = (f"the landmark model could not read the body (best score {score:.0f}, under "
                    f"{UNREAD_SCORE:g}): the surface within {100 * cells * cell:.1f} cm of {len(group)} points where "
                    f"body parts were joined (group {k + 1} of {len(groups)}) was cut off, rims left open")
            log.info("%s: landmark score %.0f; cutting off joined parts (group %d of %d, %.1f cm)", scan.path or "scan",
                     score, k + 1, len(groups), 100 * cells * cell)
            try:
                cut = cut_away(scan, group, cells * cell, note)
            except ValueError:  # nothing left: not this cut
                continue
            tried = partial.landmark_options(model, cut)
            cut_score = readability(tried) if tried else None
            if cut_score is not None and cut_score >= READ_SCORE:
                said = f"{note}; the best option then scored {cut_score:.0f}"
                return replace(cut, report=tuple(said if line == note else line for line in cut.report)), tried
    warning = (f"warning: the landmark model could not read the body made of the points (best score "
               f"{score:.0f}; on FAUST the bodies it reads score over {READ_SCORE:g}, those it "
               f"cannot under {UNREAD_SCORE:g}) and no cut of parts its surface may have joined made it readable: "
               "check the landmarks and the fit")
    return replace(scan, report=scan.report + (warning,)), options
