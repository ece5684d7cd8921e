"""``bodycorr synth``: a synthetic training database of varied bodies in varied postures, degraded like scans."""
from __future__ import annotations

from pathlib import Path

from data_schema.errors import InputError

NAME = "synth"
ORDER = 25
HELP = "generate a synthetic landmark database (MakeHuman CC0 bodies in varied postures, degraded like scans)"
DESCRIPTION = """\
Generate N synthetic scans with known landmarks and dense ground truth, as a landmark database
(OUT/manifest.json, OUT/meshes/*.ply in meters, OUT/maps/*.npz) that 'bodycorr train' and
'bodycorr evaluate' read. Bodies come from MakeHuman's CC0 macro targets (gender, age 25-74, muscle,
weight, proportions, race mix; standing heights 1.45-2.05 m), are posed in a library of named
postures (A/T pose, arms up, hands on hips, bending, twisting, squatting, kneeling, walking,
running, sitting, reaching, ...) perturbed at random within joint limits and kept free of
self-intersection, then remeshed (each scan its own connectivity, 8k-60k vertices), noised (~1 mm),
given holes where scanners miss (armpits, crotch, soles, top of the head) and small debris. Every
item's meta records its subject, posture, shape parameters, height and degradations; maps/<id>.npz
holds, per vertex, the template face and barycentric weights it came from (face -1: debris).

--variation mirrors the reference paper's training sets: 'shape' (many subjects, standard standing
postures), 'posture' (7 subjects, all postures), 'both' (about 43 subjects per 200 scans, all
postures). The same --seed gives the same bytes, whatever --workers.

example:
  bodycorr synth --n 200 --out synth_db --seed 1 --workers 2
"""


def add_arguments(parser) -> None:
    parser.add_argument("--n", type=int, required=True, metavar="N", help="number of scans")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output folder (created)")
    parser.add_argument("--seed", type=int, default=0, help="population seed (default 0)")
    parser.add_argument("--variation", choices=("shape", "posture", "both"), default="both",
                        help="what varies: shape, posture or both (default both)")
    parser.add_argument("--workers", "-j", type=int, default=1, metavar="N",
                        help="worker processes (default 1; the output does not depend on it)")


def run(args) -> int:

    from bodycorr.synth import synthesize

    if args.n < 1:
        raise InputError(f"--n must be at least 1, got {args.n}")
    if args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out exists and is not a folder", path=out, hint="give a folder to write the database in")
    manifest = synthesize(args.n, out, seed=args.seed, variation=args.variation, workers=args.workers,
                          progress=args.progress)
    if not args.quiet:
        print(f"wrote {args.n} scans: {manifest}")
    return 0
