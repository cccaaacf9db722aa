// fix ID GROUP near/walls TARGET MARGIN INTERVAL REGION [REGION ...] [exclude GROUP2]
// fix_modify ID margin MARGIN    (a new margin from the next renewal on: pycrush widens it
//                                 with the neighbour skin of a region hold)
//
// Keeps the static group TARGET equal to the atoms of GROUP that are within MARGIN of
// touching one of the REGIONs (centre inside the region and within radius + MARGIN of its
// surface), or whose centre has left one of them, and are not in GROUP2 (pycrush: the
// frozen particles of a region hold against walls at rest, whose wall forces it keeps
// itself; GROUP2's members may change between runs, TARGET follows at its next renewal). Meant for the wall fixes
// (wall/gran/region on group TARGET): a wall fix runs its region's match and surface for
// every atom of its group at every step. (At paper scale the three walls of the oedometer
// are about a third of a step, but most of that is the particles that touch them: leaving
// out the far ones gained 1.03-1.08x at 33,000 particles.)
//
// Why the wall forces stay exactly what they were with the walls on every atom: the group
// is renewed at the start of every run, after every neighbour build, and whenever INTERVAL
// seconds of simulated time have passed since it was last renewed. Between two neighbour
// builds no atom moves more than half the neighbour skin (LAMMPS rebuilds when one has);
// the caller chooses MARGIN (the skin) and INTERVAL so that what an atom moves, what a
// growing radius gains within one run (pycrush bounds it to an eighth of the skin) and what
// a wall travels in INTERVAL together stay below MARGIN. So an atom left out of TARGET
// cannot touch a wall before it is looked at again: its wall force would have been zero,
// and its wall contact history (cleared by the wall fix at its first step out of contact,
// which it spends inside TARGET) is untouched. Atoms whose centre is beyond a wall are
// always kept, so what the wall fix does with them is unchanged too.
//
// The scalar is the share of the atoms in TARGET at the last renewal, over every rank.
//
// pycrush builds this file at first use against the headers of the installed LAMMPS
// (pycrush/engine/lammps_plugins.py); plugin_record.h declares what the wheel's headers lack.
// License: MIT, as pycrush; loaded into LAMMPS, the combined program is under LAMMPS' GPL.

#include <mpi.h>

#include <cstring>
#include <string>
#include <vector>

#include "atom.h"
#include "domain.h"
#include "error.h"
#include "fix.h"
#include "group.h"
#include "lammps.h"
#include "plugin_record.h"
#include "region.h"
#include "update.h"
#include "utils.h"

using namespace LAMMPS_NS;
using namespace FixConst;

namespace {

class FixNearWalls : public Fix {
 public:
  FixNearWalls(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg < 7)
      error->all(FLERR, "fix near/walls: TARGET MARGIN INTERVAL REGION [REGION ...] expected");
    target = group->find(arg[3]);
    if (target < 0) error->all(FLERR, "fix near/walls: no group {}", arg[3]);
    if (target == 0) error->all(FLERR, "fix near/walls: the target group cannot be all");
    if (group->dynamic[target]) error->all(FLERR, "fix near/walls: the target group must be static");
    margin = utils::numeric(FLERR, arg[4], false, lmp);
    interval = utils::numeric(FLERR, arg[5], false, lmp);
    if (margin <= 0.0 || interval <= 0.0)
      error->all(FLERR, "fix near/walls: MARGIN and INTERVAL must be positive");
    for (int i = 6; i < narg; i++) {
      if (strcmp(arg[i], "exclude") == 0) {
        if (i + 2 != narg) error->all(FLERR, "fix near/walls: exclude GROUP must come last");
        exclude_name = arg[i + 1];
        break;
      }
      names.emplace_back(arg[i]);
    }
    if (names.empty()) error->all(FLERR, "fix near/walls: no REGION");
    scalar_flag = 1;
    extscalar = 0;
    global_freq = 1;
  }

  int setmask() override { return POST_NEIGHBOR | PRE_FORCE; }

  void init() override
  {
    excludebit = 0;
    if (!exclude_name.empty()) {
      int g = group->find(exclude_name);
      if (g < 0) error->all(FLERR, "fix near/walls: no group {}", exclude_name);
      excludebit = group->bitmask[g];
    }
    regions.clear();
    for (const auto &name : names) {
      Region *r = domain->get_region_by_id(name);
      if (!r) error->all(FLERR, "fix near/walls: no region {}", name);
      regions.push_back(r);
    }
  }

  void setup_pre_force(int) override { renew(); }
  void post_neighbor() override { renew(); }
  void pre_force(int) override
  {
    if (now() - last >= interval) renew();
  }

  int modify_param(int narg, char **arg) override
  {
    if (strcmp(arg[0], "margin") != 0) return 0;
    if (narg < 2) error->all(FLERR, "fix_modify near/walls: margin MARGIN expected");
    const double value = utils::numeric(FLERR, arg[1], false, lmp);
    if (value <= 0.0) error->all(FLERR, "fix_modify near/walls: MARGIN must be positive");
    margin = value;
    return 2;
  }

  double compute_scalar() override
  {
    double local[2] = {static_cast<double>(nkept), static_cast<double>(atom->nlocal)}, all[2];
    MPI_Allreduce(local, all, 2, MPI_DOUBLE, MPI_SUM, world);
    return all[1] > 0.0 ? all[0] / all[1] : 1.0;
  }

 private:
  std::vector<std::string> names;
  std::string exclude_name;
  int excludebit = 0;
  std::vector<Region *> regions;
  int target = -1;
  double margin = 0.0, interval = 0.0, last = -1e300;
  int nkept = 0;

  double now() const
  {
    return update->atime + static_cast<double>(update->ntimestep - update->atimestep) * update->dt;
  }

  void renew()
  {
    const int bit = group->bitmask[target];
    const int inverse = group->inversemask[target];
    for (Region *r : regions) r->prematch();       // moving and variable regions: where now
    double **x = atom->x;
    double *radius = atom->radius;
    int *mask = atom->mask;
    const int nlocal = atom->nlocal;
    nkept = 0;
    for (int i = 0; i < nlocal; i++) {
      bool near = false;
      if ((mask[i] & groupbit) && !(mask[i] & excludebit)) {
        for (Region *r : regions) {
          if (!r->match(x[i][0], x[i][1], x[i][2]) ||
              r->surface(x[i][0], x[i][1], x[i][2], radius[i] + margin) > 0) {
            near = true;
            break;
          }
        }
      }
      if (near) {
        mask[i] |= bit;
        nkept++;
      } else {
        mask[i] &= inverse;
      }
    }
    last = now();
  }
};

void *creator(void *lmp, int narg, char **arg)
{
  return new FixNearWalls(static_cast<LAMMPS *>(lmp), narg, arg);
}

}    // namespace

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  pycrush_plugin::register_style(lmp, handle, regfunc, "fix", "near/walls",
                                 "pycrush: keep a group of the atoms near walls for the wall "
                                 "fixes", &creator);
}
