"""Hand-built scenes for engine tests: grains placed where a test needs them."""
import numpy as np

from pycrush.mechanics import sphere_volume
from pycrush.protocol.oedometer import OedometerTest


class PlacedGrains(OedometerTest):
    """The oedometer with hand-placed grains instead of radius expansion and no consolidation:
    the plates start exactly touching the column of grains."""

    def __init__(self, cfg, run_dir, centres, radii):
        super().__init__(cfg, run_dir, progress=False)
        self.centres, self.radii = np.asarray(centres, float), np.asarray(radii, float)

    def prepare(self):
        n = len(self.radii)
        rho = self.cfg.simulation_density
        self.session.create_particles(np.arange(1, n + 1), self.centres, self.radii,
                                      rho * sphere_volume(self.radii),
                                      generation=np.zeros(n, np.int64), parent=np.zeros(n, np.int64),
                                      strength=np.zeros(n), growing=np.zeros(n, np.int64))
        self.mass_initial = float(rho * sphere_volume(self.radii).sum())
        self.apply_templates("consolidate")     # the loading contact law, velocities zero
        top = float(np.max(self.centres[:, 2] + self.radii))
        self.session.set_variable("pc_ztop0", top)
        self.z_bottom0, self.z_top0 = 0.0, top
        self.set_timestep(self.timestep_for(self.radii.min()))

    def consolidate(self):
        pass
