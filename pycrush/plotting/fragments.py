"""3D drawing of fragment configurations inside their parent sphere."""
from __future__ import annotations

import numpy as np


def plot_configurations(configs, path=None, expanded: bool = False):
    """One 3D panel per configuration: the parent as a wire frame, the fragments coloured by
    construction layer (user patterns, layer 0, in one colour). ``expanded``: radii after
    the linear expansion (s r), which overlap each other by design."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig = plt.figure(figsize=(3.2 * len(configs), 3.9))
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    cmap = plt.get_cmap("viridis")
    layers = sorted({int(l) for cfg in configs for l in cfg.layer})

    def colour(layer: int):
        # the same colour for the same layer in every panel
        return cmap(layers.index(layer) / max(len(layers) - 1, 1))

    for i, cfg in enumerate(configs):
        ax = fig.add_subplot(1, len(configs), i + 1, projection="3d")
        ax.plot_wireframe(*sphere, color="0.7", linewidth=0.3)
        scale = cfg.expansion_factor if expanded else 1.0
        for c, r, layer in zip(cfg.centres, cfg.radii * scale, cfg.layer):
            ax.plot_surface(*(c[:, None, None] + r * sphere), color=colour(int(layer)),
                            linewidth=0, shade=True, alpha=0.95)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlim(-1, 1), ax.set_ylim(-1, 1), ax.set_zlim(-1, 1)
        ax.set_axis_off()
        ax.set_title(f"{cfg.name}: {cfg.count} fragments\nphi = {cfg.solid_fraction:.3f}, "
                     f"s = {cfg.expansion_factor:.3f}", fontsize=9)
    handles = [Patch(color=colour(l), label=f"layer {l}" if l else "user pattern") for l in layers]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("radii after expansion (s r)" if expanded else "inscribed radii (before expansion)",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig
