// fix ID ACTIVE skip/frozen/pairs
//
// While this fix is defined, the pair style computes no pair in which neither atom is in
// group ACTIVE. Meant for a static solve in which every other atom is frozen (zero
// velocity and spin, forces zeroed by fix freeze, no integrator moving it): such a pair's
// force acts only on atoms that do not move, and its contact history would not change, so
// skipping it leaves the history exactly as it was and the solve of the active atoms
// unchanged, at the cost of the active atoms' pairs only.
//
// How: after each neighbour build the fix makes its own list of the pair style's I atoms
// that are in ACTIVE or have a neighbour in it, and hands that list to the pair style for
// the force computation only (swapped in at pre_force, the full list put back at
// post_force), so neighbour builds, the history fix and every other user of the list see
// it whole. A skipped I atom's neighbour entries and history stay where they are.
//
// pycrush builds this file at first use against the headers of the installed LAMMPS
// (pycrush/engine/lammps_plugins.py); plugin_record.h declares what the wheel's headers lack.
// License: MIT, as pycrush; loaded into LAMMPS, the combined program is under LAMMPS' GPL.

#include <mpi.h>

#include "atom.h"
#include "error.h"
#include "fix.h"
#include "force.h"
#include "lammps.h"
#include "memory.h"
#include "neigh_list.h"
#include "pair.h"
#include "plugin_record.h"


using namespace LAMMPS_NS;
using namespace FixConst;

namespace {

class FixSkipFrozenPairs : public Fix {
 public:
  FixSkipFrozenPairs(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg != 3) error->all(FLERR, "fix skip/frozen/pairs takes no arguments after its style");
    scalar_flag = 1;        // the share of the pair style's I atoms kept at the last build,
                            // over every rank
    extscalar = 0;
    global_freq = 1;
  }

  ~FixSkipFrozenPairs() override
  {
    restore();
    memory->destroy(kept);
  }

  int setmask() override { return POST_NEIGHBOR | PRE_FORCE | POST_FORCE; }

  void init() override
  {
    if (!force->pair) error->all(FLERR, "fix skip/frozen/pairs needs a pair style");
  }

  void setup_post_neighbor() override { post_neighbor(); }
  void post_neighbor() override { build(); }
  void setup_pre_force(int) override { swap(); }
  void pre_force(int) override { swap(); }
  void setup(int) override { restore(); }
  void post_force(int) override { restore(); }

  double compute_scalar() override
  {
    double local[2] = {static_cast<double>(nkept), static_cast<double>(ninum)}, all[2];
    MPI_Allreduce(local, all, 2, MPI_DOUBLE, MPI_SUM, world);     // over every rank
    return all[1] > 0.0 ? all[0] / all[1] : 1.0;
  }

 private:
  NeighList *list = nullptr;
  int *kept = nullptr;
  int maxkept = 0, nkept = 0, ninum = 0;
  int *full_ilist = nullptr;
  int full_inum = 0;
  bool swapped = false;

  void build()
  {
    restore();
    list = force->pair->list;
    if (!list) error->all(FLERR, "fix skip/frozen/pairs: the pair style has no neighbour list");
    int *mask = atom->mask;
    ninum = list->inum;
    if (ninum > maxkept) {
      maxkept = ninum;
      memory->destroy(kept);
      memory->create(kept, maxkept, "skip/frozen/pairs:kept");
    }
    nkept = 0;
    for (int ii = 0; ii < ninum; ii++) {
      const int i = list->ilist[ii];
      bool keep = mask[i] & groupbit;
      const int *jlist = list->firstneigh[i];
      for (int jj = 0; !keep && jj < list->numneigh[i]; jj++)
        keep = mask[jlist[jj] & NEIGHMASK] & groupbit;
      if (keep) kept[nkept++] = i;
    }
  }

  void swap()
  {
    if (swapped || !list || list != force->pair->list || list->inum != ninum) return;
    full_ilist = list->ilist;
    full_inum = list->inum;
    list->ilist = kept;
    list->inum = nkept;
    swapped = true;
  }

  void restore()
  {
    if (!swapped) return;
    list->ilist = full_ilist;
    list->inum = full_inum;
    swapped = false;
  }
};

void *creator(void *lmp, int narg, char **arg)
{
  return new FixSkipFrozenPairs(static_cast<LAMMPS *>(lmp), narg, arg);
}

}    // namespace

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  pycrush_plugin::register_style(lmp, handle, regfunc, "fix", "skip/frozen/pairs",
                                 "pycrush: skip pairs of two frozen atoms in the pair style's "
                                 "force loop", &creator);
}
