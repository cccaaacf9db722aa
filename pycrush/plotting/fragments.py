"""3D drawing of fragment configurations inside their parent sphere."""
from __future__ import annotations

import numpy as np


def plot_configurations(configs, path=None, expanded: bool = False):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(3.2 * len(configs), 3.6))
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    cmap = plt.get_cmap("viridis")
    for i, cfg in enumerate(configs):
        ax = fig.add_subplot(1, len(configs), i + 1, projection="3d")
        ax.plot_wireframe(*sphere, color="0.7", linewidth=0.3)
        scale = cfg.expansion_factor if expanded else 1.0
        for c, r, l in zip(cfg.centres, cfg.radii * scale, cfg.layer):
            ax.plot_surface(*(c[:, None, None] + r * sphere), color=cmap(min(max(l - 1, 0), 4) / 4)  # same colour per layer,
                            linewidth=0, shade=True, alpha=0.95)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlim(-1, 1), ax.set_ylim(-1, 1), ax.set_zlim(-1, 1)
        ax.set_axis_off()
        ax.set_title(f"{cfg.count} fragments\nphi = {cfg.solid_fraction:.3f}, s = "
                     f"{cfg.expansion_factor:.3f}", fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig
