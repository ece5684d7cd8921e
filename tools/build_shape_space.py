"""Build the default template's shape space: PCA of the synthetic population's rest-pose bodies.

Run ``python tools/build_shape_space.py`` (no ``anny`` needed: it uses the committed macro-target
asset of ``bodycorr synth``). It samples ``--n`` adults exactly as ``bodycorr synth`` does
(:meth:`bodycorr.synth.shape.ShapeModel.sample`), takes their rest-pose vertices and joints, learns a
scikit-learn PCA of them and keeps the first components that explain ``--variance`` of the shape
variation (at most ``--max-components``). Each component is stored one standard deviation long, so
fitted coefficients read as standard deviations. Bodies are scaled to the template's height first
(the skeleton's scale sets the size). Writes ``bodycorr/assets/default.shapespace.npz``.

Optionally ``--template T.template.npz`` builds the space for another template made from the default
one (e.g. ``bodycorr template --edge-length 16``): the bodies are carried over by the closest points
of the default template's surface (face, barycentric weights), as the skinning weights were.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bodycorr.assets import default_template  # noqa: E402
from bodycorr.synth.shape import ShapeModel  # noqa: E402
from data_schema.shape_space import ShapeSpace, save_shape_space  # noqa: E402
from data_schema.skeleton import JOINT_INDEX  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "bodycorr" / "assets" / "default.shapespace.npz"


def sample_bodies(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, V, 3) rest vertices and (n, 18, 3) joints of ``n`` synthetic adults, each scaled about its
    pelvis joint to the template's standing height, the pelvis moved onto the template's.

    Why scaled: the skeleton's own uniform scale already sets a body's size; a space that also held
    stature (97% of the raw bodies' variance) would make the two nearly interchangeable and the
    joint fit ill-conditioned; likewise a body's position is the skeleton's translation. So the space
    holds shape at a fixed height and pelvis position: build, proportions.
    """
    model = ShapeModel()
    base = model.template
    pelvis = base.joints[JOINT_INDEX["pelvis"]]
    rng = np.random.default_rng(seed)
    verts, joints = [], []
    for _ in range(n):
        params, _ = model.sample(rng)
        v, j = model.body(params)
        f = base.height / float(np.ptp(v[:, 1]))
        own = j[JOINT_INDEX["pelvis"]]
        verts.append(pelvis + f * (v - own))
        joints.append(pelvis + f * (j - own))
    return np.array(verts), np.array(joints)


def learn(verts: np.ndarray, joints: np.ndarray, variance: float, max_components: int) -> tuple[ShapeSpace, dict]:
    """PCA (scikit-learn) of vertices and joints together; components scaled to one standard deviation."""
    from sklearn.decomposition import PCA

    n, nv, _ = verts.shape
    data = np.concatenate([verts.reshape(n, -1), joints.reshape(n, -1)], axis=1)
    pca = PCA(n_components=min(max_components, n - 1), svd_solver="full").fit(data)
    ratio = np.cumsum(pca.explained_variance_ratio_)
    k = int(min(np.searchsorted(ratio, variance) + 1, len(ratio)))
    comps = pca.components_[:k] * np.sqrt(pca.explained_variance_[:k])[:, None]
    mean = pca.mean_
    space = ShapeSpace(mean_vertices=mean[: 3 * nv].reshape(nv, 3), mean_joints=mean[3 * nv:].reshape(-1, 3),
                       vertex_components=comps[:, : 3 * nv].reshape(k, nv, 3),
                       joint_components=comps[:, 3 * nv:].reshape(k, -1, 3))
    info = {"explained_variance_ratio": [round(float(r), 6) for r in pca.explained_variance_ratio_[:k]],
            "explained_variance_total": round(float(ratio[k - 1]), 6)}
    return space, info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=600, help="synthetic bodies sampled (default 600)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variance", type=float, default=0.995, help="fraction of the shape variance kept")
    ap.add_argument("--max-components", type=int, default=12)
    ap.add_argument("--template", help="build for this template (made from the default one) instead")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    verts, joints = sample_bodies(args.n, args.seed)
    base = default_template()
    name = base.name
    if args.template:
        from data_schema.template import load_template
        from fitting import closest_points_on_mesh

        tpl = load_template(args.template)
        _, tri, bary, _ = closest_points_on_mesh(base.vertices, base.faces, tpl.vertices)
        corners = base.faces[tri]
        verts = np.einsum("kc,nkcd->nkd", bary, verts[:, corners])
        name = tpl.name
    space, info = learn(verts, joints, args.variance, args.max_components)
    space = ShapeSpace(space.mean_vertices, space.mean_joints, space.vertex_components, space.joint_components,
                       template=name, meta={**info, "source": f"bodycorr synth shape sampler, n={args.n}, "
                                            f"seed={args.seed}, rest pose; sklearn PCA"})
    save_shape_space(space, args.out)
    print(f"{args.out}: {space.n_components} components, {100 * info['explained_variance_total']:.2f}% of the "
          f"variance; first: {info['explained_variance_ratio'][:5]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
