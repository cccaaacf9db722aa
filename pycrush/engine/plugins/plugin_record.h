// The record a LAMMPS plugin registers its styles with, as LAMMPS' PLUGIN package reads it
// (lammpsplugin.h, which the lammps wheel does not ship with its other headers), and a
// helper that registers one style. Shared by pycrush's plugin sources.
#ifndef PYCRUSH_PLUGIN_RECORD_H
#define PYCRUSH_PLUGIN_RECORD_H

#include "lammps.h"

extern "C" {
typedef void *(lammpsplugin_factory1)(void *);
typedef void *(lammpsplugin_factory2)(void *, int, char **);
typedef struct {
  const char *version;
  const char *style;
  const char *name;
  const char *info;
  const char *author;
  union {
    lammpsplugin_factory1 *v1;
    lammpsplugin_factory2 *v2;
  } creator;
  void *handle;
} lammpsplugin_t;
typedef void (*lammpsplugin_regfunc)(lammpsplugin_t *, void *);
}

namespace pycrush_plugin {

// register the style ``name`` of kind ``style`` ("fix", "compute", ...) made by ``creator``
inline void register_style(void *lmp, void *handle, void *regfunc, const char *style,
                           const char *name, const char *info, lammpsplugin_factory2 *creator)
{
  lammpsplugin_t plugin{};
  plugin.version = static_cast<LAMMPS_NS::LAMMPS *>(lmp)->version;
  plugin.style = style;
  plugin.name = name;
  plugin.info = info;
  plugin.author = "pycrush";
  plugin.creator.v2 = creator;
  plugin.handle = handle;
  reinterpret_cast<lammpsplugin_regfunc>(regfunc)(&plugin, lmp);
}

}    // namespace pycrush_plugin

#endif
