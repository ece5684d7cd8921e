"""``bodycorr template``: write the rigged template as a mesh, a landmark file and a picture."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from data_schema.atomic import atomic_path

NAME = "template"
HELP = "write the rigged template (mesh, landmarks, picture) to a folder"
DESCRIPTION = """\
Write the rigged template that bodycorr fits to scans: DIR/template.ply (the mesh, each vertex
coloured by the bone that moves it most), DIR/landmarks.json (its 14 landmarks in meters, in the
landmark-file format that every bodycorr command reads) and DIR/template.png (front and side
views with the landmarks and the 17-bone skeleton). Without --template this is the default
template shipped with bodycorr (the MakeHuman CC0 body).

With --from-mesh MESH a human mesh of your own (standing roughly upright) becomes the template: its
14 landmarks are predicted (the landmark model's best option, as 'bodycorr landmarks' writes it),
its skeleton placed inside the body from them and its skinning weights found by bone-heat
diffusion; the result is also written as DIR/template.template.npz, for --template of every command.

With --edge-length MM the template is first remeshed evenly (edges of about MM millimetres,
shorter where the body curves; skinning weights carried over, landmarks moved to the nearest new
vertex) and also written as DIR/template.template.npz, ready for --template of every command.
The default template has MakeHuman's uneven mesh (dense face and hands, 2 cm edges on the legs);
an even one covers a scan more uniformly, e.g. 16 mm gives ~8.4k vertices, fits faster and
lowers the shape distance on FAUST from ~3.1 to ~2.4 mm (benchmarks/RESULTS.md).

example:
  bodycorr template --out /tmp/template
  bodycorr template --out /tmp/mine --template my.template.npz
  bodycorr template --out /tmp/even --edge-length 16
  bodycorr template --from-mesh my_body.ply --out /tmp/my_template
  bodycorr fit scan.ply --landmarks scan.json --template /tmp/even/template.template.npz --out /tmp/fit
"""
ORDER = 90

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created if needed)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--template", type=Path, default=None, metavar="PATH",
                        help="a *.template.npz written by bodycorr (default: the template shipped with bodycorr)")
    source.add_argument("--from-mesh", type=Path, default=None, metavar="MESH",
                        help="rig this human mesh (.ply, .obj, .off, .stl) and find its 14 landmarks")
    parser.add_argument("--model", metavar="MODEL", help="--from-mesh: landmark model (default: the shipped model)")
    parser.add_argument("--units", default="auto", help="--from-mesh: units of the mesh: auto, m, cm, mm, in")
    parser.add_argument("--edge-length", type=float, default=None, metavar="MM",
                        help="remesh the template evenly with edges of about MM millimetres (e.g. 16) and also "
                             "write DIR/template.template.npz")


def export_template(template, out: Path) -> dict[str, Path]:
    """Write ``template.ply``, ``landmarks.json`` and ``template.png`` into ``out``; returns the paths."""
    import trimesh

    from data_schema.landmark_io import write_landmarks

    from ..render import Panel, bone_colors, render_panels, rig_layers

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"mesh": out / "template.ply", "landmarks": out / "landmarks.json", "picture": out / "template.png"}

    colors = (bone_colors(template.weights.shape[1])[template.dominant_bone] * 255).round().astype(np.uint8)
    mesh = trimesh.Trimesh(template.vertices, template.faces, vertex_colors=colors, process=False)
    with atomic_path(paths["mesh"]) as tmp:
        mesh.export(tmp, file_type="ply")

    write_landmarks(paths["landmarks"], template.landmarks, "m", template=template.name,
                    vertex_ids={n: int(i) for n, i in zip(_names(), template.landmark_ids)})

    layers = rig_layers(template.vertices, template.faces, template.weights, template.joints, template.landmarks)
    see_through = rig_layers(template.vertices, template.faces, template.weights, template.joints,
                             template.landmarks, alpha=0.35)
    panels = [
        Panel(layers, title="front", view="front"),
        Panel(layers, title="subject's left side", view="left"),
        Panel(layers, title="back", view="back"),
        Panel(see_through, title="skeleton inside the body (see-through, 30 deg)", view=(10, 30)),
    ]
    render_panels(panels, paths["picture"], panel_size=(4, 6), dpi=110,
                  title=f"{template.name}: {len(template.vertices)} vertices, {len(template.faces)} faces, "
                        f"height {template.height:.3f} m; colour = dominant bone")
    return paths


def _names():
    from data_schema.landmarks import LANDMARK_NAMES

    return LANDMARK_NAMES


def template_from_file(path, model=None, units: str = "auto"):
    """A rigged template from a human mesh file: the landmark model's best option gives the 14
    landmark vertices, :func:`fitting.template_from_mesh` the skeleton and the skinning weights.

    The landmarks are predicted as the fit predicts them on a scan
    (:func:`bodycorr.pipeline.fitting_model`: without the elbow steps around the arm), so that the
    template's landmark vertices follow the convention of the targets they are fitted to."""
    from data_schema.scan import load_scan
    from fitting import template_from_mesh

    from ..human import check_human
    from ..model_assets import load_model
    from ..pipeline import fitting_model

    landmark_model = fitting_model(load_model(model))
    scan = load_scan(path, units=units)
    check_human(scan)
    best = landmark_model.predict(scan)[0]
    if best.chirality < 0:
        log.warning("%s: the landmarks look mirrored (left/right exchanged): check template.png", path)
    return template_from_mesh(scan.vertices, scan.faces, best.vertex_ids, name=Path(path).stem,
                              meta={"source": str(path), "landmarks": "predicted by the landmark model"})


def run(args) -> int:
    from data_schema.errors import InputError
    from data_schema.template import load_template

    from ..assets import default_template

    if args.out.exists() and not args.out.is_dir():
        raise InputError("--out is an existing file, not a folder", path=args.out,
                         hint="give a folder (it is created if needed)")
    if args.edge_length is not None and not 1.0 <= args.edge_length <= 100.0:
        raise InputError(f"--edge-length {args.edge_length:g} mm is outside 1-100 mm",
                         hint="give millimetres, e.g. --edge-length 16")
    if args.from_mesh is not None:
        template = template_from_file(args.from_mesh, model=args.model, units=args.units)
    else:
        template = load_template(args.template) if args.template is not None else default_template()
    if args.edge_length is not None or args.from_mesh is not None:
        from data_schema.template import save_template

        if args.edge_length is not None:
            from fitting import remesh_template

            template = remesh_template(template, args.edge_length / 1000.0)
        args.out.mkdir(parents=True, exist_ok=True)
        npz = save_template(template, args.out / "template.template.npz")  # atomic itself
        log.info("wrote template: %s (%d vertices)", npz, len(template.vertices))
    paths = export_template(template, args.out)
    for kind, p in paths.items():
        log.info("wrote %s: %s", kind, p)
    return 0
