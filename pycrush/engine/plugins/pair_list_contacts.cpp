// compute ID GROUP contacts/local/pairlist
// compute ID GROUP contact/atom/pairlist
//
// The contacts of LAMMPS' `compute pair/local force dx dy dz cutoff radius` (with the pair's
// two atom ids of `compute property/local patom1 patom2 cutoff radius` as two more columns)
// and the per-atom contact count of `compute contact/atom`, computed the same way, pair for
// pair, but from a neighbour list that LAMMPS can make a copy of the pair style's own list.
//
// Why: those built-in computes ask for an occasional list of size, not history, kind, and
// the granular pair style's list is a history list, so LAMMPS cannot copy it and builds each
// of them from the bins again after every re-neighbouring (Neighbor::morph_copy_trim needs
// the history flags to agree). A static hold re-neighbours at every run (each starts with
// 'pre yes'), and its halt rule reads a contact count and a pair table every few steps:
// four full builds after each one the pair style needs, and at 50,000 particles with small
// fragments among large grains the bin builds were 69 % of a held step (docs/paper-scale.md).
// These computes ask for a size + history occasional list, which LAMMPS turns into a copy of
// the pair style's list (a few pointers, no search): the same pairs, in the same order.
//
// contacts/local/pairlist: one row per pair of touching atoms (distance below the sum of the
// radii), both in GROUP, each pair once over all ranks (the tag rule of pair/local for a
// ghost partner with newton off): columns force (r * fpair of the pair style's single(),
// the normal force), dx dy dz (x_i - x_j), id_i, id_j.
// contact/atom/pairlist: per atom of GROUP, the number of its touching partners (the
// neighbours counted, as contact/atom, whatever their group).
//
// pycrush builds this file at first use against the headers of the installed LAMMPS
// (pycrush/engine/lammps_plugins.py). License: MIT, as pycrush; loaded into LAMMPS, the
// combined program is under LAMMPS' GPL.

#include <cmath>
#include <cstring>

#include "atom.h"
#include "comm.h"
#include "compute.h"
#include "error.h"
#include "force.h"
#include "lammps.h"
#include "memory.h"
#include "neigh_list.h"
#include "neighbor.h"
#include "pair.h"
#include "plugin_record.h"
#include "update.h"


using namespace LAMMPS_NS;

namespace {

// the flags of the granular pair styles' own request, as an occasional list: a copy of it
constexpr int PAIR_LIST_COPY =
    NeighConst::REQ_SIZE | NeighConst::REQ_HISTORY | NeighConst::REQ_OCCASIONAL;

class ComputeContactsLocal : public Compute {
 public:
  static constexpr int NCOLS = 6;

  ComputeContactsLocal(LAMMPS *lmp, int narg, char **arg) : Compute(lmp, narg, arg)
  {
    if (narg != 3) error->all(FLERR, "compute contacts/local/pairlist takes no arguments");
    if (!atom->radius_flag) error->all(FLERR, "compute contacts/local/pairlist needs radii");
    local_flag = 1;
    size_local_cols = NCOLS;
  }

  ~ComputeContactsLocal() override { memory->destroy(rows); }

  void init() override
  {
    if (!force->pair || !force->pair->single_enable)
      error->all(FLERR, "compute contacts/local/pairlist needs a pair style with single()");
    neighbor->add_request(this, PAIR_LIST_COPY);
  }

  void init_list(int, NeighList *ptr) override { list = ptr; }

  void compute_local() override
  {
    invoked_local = update->ntimestep;
    neighbor->build_one(list);
    const int n = pairs(false);
    if (n > nmax) {
      nmax = n + n / 4 + 1000;
      memory->destroy(rows);
      memory->create(rows, nmax, NCOLS, "contacts/local/pairlist:rows");
    }
    array_local = rows;
    size_local_rows = n;
    pairs(true);
  }

  double memory_usage() override { return static_cast<double>(nmax) * NCOLS * sizeof(double); }

 private:
  NeighList *list = nullptr;
  double **rows = nullptr;
  int nmax = 0;

  // the loop of ComputePairLocal::compute_pairs with 'cutoff radius', both atoms in the group
  int pairs(bool fill)
  {
    double **x = atom->x;
    double *radius = atom->radius;
    tagint *tag = atom->tag;
    int *type = atom->type;
    int *mask = atom->mask;
    const int nlocal = atom->nlocal;
    const int newton_pair = force->newton_pair;
    double *special_coul = force->special_coul;
    double *special_lj = force->special_lj;
    Pair *pair = force->pair;
    int m = 0;
    for (int ii = 0; ii < list->inum; ii++) {
      const int i = list->ilist[ii];
      if (!(mask[i] & groupbit)) continue;
      const double xtmp = x[i][0], ytmp = x[i][1], ztmp = x[i][2];
      const tagint itag = tag[i];
      const int *jlist = list->firstneigh[i];
      const int jnum = list->numneigh[i];
      for (int jj = 0; jj < jnum; jj++) {
        int j = jlist[jj];
        const double factor_lj = special_lj[sbmask(j)];
        const double factor_coul = special_coul[sbmask(j)];
        j &= NEIGHMASK;
        if (!(mask[j] & groupbit)) continue;
        if (newton_pair == 0 && j >= nlocal) {
          const tagint jtag = tag[j];
          if (itag > jtag) {
            if ((itag + jtag) % 2 == 0) continue;
          } else if (itag < jtag) {
            if ((itag + jtag) % 2 == 1) continue;
          } else {
            if (x[j][2] < ztmp) continue;
            if (x[j][2] == ztmp) {
              if (x[j][1] < ytmp) continue;
              if (x[j][1] == ytmp && x[j][0] < xtmp) continue;
            }
          }
        }
        const double delx = xtmp - x[j][0], dely = ytmp - x[j][1], delz = ztmp - x[j][2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        const double radsum = radius[i] + radius[j];
        if (rsq >= radsum * radsum) continue;
        if (fill) {
          double fpair = 0.0;
          pair->single(i, j, type[i], type[j], rsq, factor_coul, factor_lj, fpair);
          double *row = rows[m];
          row[0] = sqrt(rsq) * fpair;
          row[1] = delx;
          row[2] = dely;
          row[3] = delz;
          row[4] = static_cast<double>(itag);
          row[5] = static_cast<double>(tag[j]);
        }
        m++;
      }
    }
    return m;
  }
};

class ComputeContactAtom : public Compute {
 public:
  ComputeContactAtom(LAMMPS *lmp, int narg, char **arg) : Compute(lmp, narg, arg)
  {
    if (narg != 3) error->all(FLERR, "compute contact/atom/pairlist takes no arguments");
    if (!atom->radius_flag) error->all(FLERR, "compute contact/atom/pairlist needs radii");
    peratom_flag = 1;
    size_peratom_cols = 0;
    comm_reverse = 1;
  }

  ~ComputeContactAtom() override { memory->destroy(contact); }

  void init() override
  {
    if (!force->pair) error->all(FLERR, "compute contact/atom/pairlist needs a pair style");
    neighbor->add_request(this, PAIR_LIST_COPY);
  }

  void init_list(int, NeighList *ptr) override { list = ptr; }

  // the loop of ComputeContactAtom::compute_peratom, every neighbour counted
  void compute_peratom() override
  {
    invoked_peratom = update->ntimestep;
    if (atom->nmax > nmax) {
      memory->destroy(contact);
      nmax = atom->nmax;
      memory->create(contact, nmax, "contact/atom/pairlist:contact");
      vector_atom = contact;
    }
    neighbor->build_one(list);
    double **x = atom->x;
    double *radius = atom->radius;
    int *mask = atom->mask;
    const int nall = atom->nlocal + atom->nghost;
    for (int i = 0; i < nall; i++) contact[i] = 0.0;
    for (int ii = 0; ii < list->inum; ii++) {
      const int i = list->ilist[ii];
      const bool igroup = mask[i] & groupbit;
      const double xtmp = x[i][0], ytmp = x[i][1], ztmp = x[i][2];
      const double radi = radius[i];
      const int *jlist = list->firstneigh[i];
      const int jnum = list->numneigh[i];
      for (int jj = 0; jj < jnum; jj++) {
        const int j = jlist[jj] & NEIGHMASK;
        const bool jgroup = mask[j] & groupbit;
        if (!igroup && !jgroup) continue;
        const double delx = xtmp - x[j][0], dely = ytmp - x[j][1], delz = ztmp - x[j][2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        const double radsum = radi + radius[j];
        if (rsq <= radsum * radsum) {
          if (igroup) contact[i] += 1.0;
          if (jgroup) contact[j] += 1.0;
        }
      }
    }
    if (force->newton_pair) comm->reverse_comm(this);
  }

  int pack_reverse_comm(int n, int first, double *buf) override
  {
    int m = 0;
    for (int i = first; i < first + n; i++) buf[m++] = contact[i];
    return m;
  }

  void unpack_reverse_comm(int n, int *idx, double *buf) override
  {
    for (int i = 0; i < n; i++) contact[idx[i]] += buf[i];
  }

  double memory_usage() override { return static_cast<double>(nmax) * sizeof(double); }

 private:
  NeighList *list = nullptr;
  double *contact = nullptr;
  int nmax = 0;
};

void *contacts_local(void *lmp, int narg, char **arg)
{
  return new ComputeContactsLocal(static_cast<LAMMPS *>(lmp), narg, arg);
}

void *contact_atom(void *lmp, int narg, char **arg)
{
  return new ComputeContactAtom(static_cast<LAMMPS *>(lmp), narg, arg);
}

}    // namespace

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  pycrush_plugin::register_style(lmp, handle, regfunc, "compute", "contacts/local/pairlist",
                                 "pycrush: touching pairs (force dx dy dz id1 id2) from a copy "
                                 "of the pair list", &contacts_local);
  pycrush_plugin::register_style(lmp, handle, regfunc, "compute", "contact/atom/pairlist",
                                 "pycrush: contact count per atom from a copy of the pair list",
                                 &contact_atom);
}
