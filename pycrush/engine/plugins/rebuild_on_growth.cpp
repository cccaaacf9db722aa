// fix ID GROUP rebuild/on/growth BOUND
//
// Has LAMMPS build its neighbour lists at the step where, since the last build, an atom of
// GROUP would have moved plus grown past half the skin, or grown past BOUND [m].
// LAMMPS rebuilds its lists when an atom has moved half the skin, never because a radius
// grew (fix adapt changes radii; the distance check watches positions only), yet a pair
// left out of the list at a build is sure to stay out of contact only while the two atoms'
// moves plus growths stay within the skin: each within half of it. Without this fix every
// run of a growth ramp had to start with a full setup ('run ... pre yes', whose build
// bounded what the run could miss) and stay below a growth per run; with it, the runs of a
// ramp go on 'pre no' and no contact is missed (tests/engine/test_lammps_engine.py,
// docs/lammps-pitfalls.md 30).
// `fix_modify ID bound B` sets BOUND; B = 0: the fix does nothing (no ramp running).
//
// The positions and radii at the last build are kept by local atom index: LAMMPS exchanges
// and sorts atoms only at a build, so between two builds an atom keeps its index. Every
// rank takes the same decision (the largest values over all ranks).
//
// pycrush builds this file at first use against the headers of the installed LAMMPS
// (pycrush/engine/lammps_plugins.py); plugin_record.h declares what the wheel's headers lack.
// License: MIT, as pycrush; loaded into LAMMPS, the combined program is under LAMMPS' GPL.

#include <mpi.h>

#include <cmath>
#include <cstring>

#include "atom.h"
#include "error.h"
#include "fix.h"
#include "lammps.h"
#include "memory.h"
#include "neighbor.h"
#include "update.h"
#include "utils.h"
#include "plugin_record.h"

using namespace LAMMPS_NS;
using namespace FixConst;

namespace {

class FixRebuildOnGrowth : public Fix {
 public:
  FixRebuildOnGrowth(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg != 4) error->all(FLERR, "fix rebuild/on/growth: BOUND expected after the style");
    bound = utils::numeric(FLERR, arg[3], false, lmp);
    if (bound < 0.0) error->all(FLERR, "fix rebuild/on/growth: BOUND must be >= 0");
    if (!atom->radius_flag) error->all(FLERR, "fix rebuild/on/growth needs per-atom radii");
    force_reneighbor = 1;       // Neighbor::decide() asks this fix at every step
    next_reneighbor = -1;
    scalar_flag = 1;            // builds this fix has asked for so far
    extscalar = 0;
    global_freq = 1;
  }

  ~FixRebuildOnGrowth() override
  {
    memory->destroy(x_build);
    memory->destroy(r_build);
    memory->destroy(r_prev);
  }

  // After the step's move and before LAMMPS decides on a build (post_integrate comes
  // between the two): a build at this very step where this step's growth (fix adapt grows
  // radii later in the step, at pre_force; as much as in the last step: a linear ramp grows
  // exactly that) would take a radius past BOUND, or an atom's move plus growth past half
  // the skin. LAMMPS' own check (the move past half the skin) stays as it is.
  int setmask() override { return POST_NEIGHBOR | POST_INTEGRATE; }

  void setup_post_neighbor() override { post_neighbor(); }

  void post_neighbor() override
  {
    const int nlocal = atom->nlocal;
    if (nlocal > nmax) {
      nmax = atom->nmax;
      memory->destroy(x_build);
      memory->destroy(r_build);
      memory->destroy(r_prev);
      memory->create(x_build, nmax, 3, "rebuild/on/growth:x_build");
      memory->create(r_build, nmax, "rebuild/on/growth:r_build");
      memory->create(r_prev, nmax, "rebuild/on/growth:r_prev");
    }
    const double *radius = atom->radius;
    double **x = atom->x;
    for (int i = 0; i < nlocal; i++) {
      r_build[i] = r_prev[i] = radius[i];
      x_build[i][0] = x[i][0];
      x_build[i][1] = x[i][1];
      x_build[i][2] = x[i][2];
    }
    ncaptured = nlocal;
  }

  void post_integrate() override
  {
    if (bound <= 0.0) return;
    const double *radius = atom->radius;
    double **x = atom->x;
    const int *mask = atom->mask;
    const int nlocal = atom->nlocal;
    if (nlocal != ncaptured)
      error->one(FLERR, "fix rebuild/on/growth: atoms changed without a neighbour build");
    // largest over the atoms, by the end of this step: growth since the build; move plus
    // growth since the build
    double local[2] = {0.0, 0.0}, all[2];
    for (int i = 0; i < nlocal; i++) {
      if (!(mask[i] & groupbit)) continue;
      const double step = radius[i] - r_prev[i];
      const double grown = radius[i] - r_build[i] + (step > 0.0 ? step : 0.0);
      const double dx = x[i][0] - x_build[i][0], dy = x[i][1] - x_build[i][1],
                   dz = x[i][2] - x_build[i][2];
      const double e = sqrt(dx * dx + dy * dy + dz * dz) + (grown > 0.0 ? grown : 0.0);
      if (grown > local[0]) local[0] = grown;
      if (e > local[1]) local[1] = e;
      r_prev[i] = radius[i];
    }
    MPI_Allreduce(local, all, 2, MPI_DOUBLE, MPI_MAX, world);
    if (all[0] > bound || all[1] > 0.5 * neighbor->skin) {
      next_reneighbor = update->ntimestep;      // Neighbor::decide(), next in this step
      nforced++;
    }
  }

  int modify_param(int narg, char **arg) override
  {
    if (strcmp(arg[0], "bound") != 0) return 0;
    if (narg < 2) error->all(FLERR, "fix_modify rebuild/on/growth: bound BOUND expected");
    const double value = utils::numeric(FLERR, arg[1], false, lmp);
    if (value < 0.0) error->all(FLERR, "fix_modify rebuild/on/growth: BOUND must be >= 0");
    bound = value;
    return 2;
  }

  double compute_scalar() override { return static_cast<double>(nforced); }

 private:
  double bound = 0.0;
  double **x_build = nullptr;
  double *r_build = nullptr, *r_prev = nullptr;
  int nmax = 0, ncaptured = 0;
  long nforced = 0;
};

void *creator(void *lmp, int narg, char **arg)
{
  return new FixRebuildOnGrowth(static_cast<LAMMPS *>(lmp), narg, arg);
}

}    // namespace

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  pycrush_plugin::register_style(lmp, handle, regfunc, "fix", "rebuild/on/growth",
                                 "pycrush: a neighbour-list build when radii have grown by a "
                                 "bound since the last one", &creator);
}
