"""Run a module as __main__ where only the standard library, ROS and the given top-level
modules can be imported: every other import fails as it would on a ROS install without them.

    python declared_only.py ALLOWED_JSON FORBIDDEN_JSON MODULE [ARGS...]

ALLOWED_JSON: top-level module names besides the standard library; FORBIDDEN_JSON: module
names (dotted, e.g. nhsmc_ros.mcap_io.bag) that must not be imported at all.
"""

from __future__ import annotations

import importlib.abc
import json
import runpy
import sys


class DeclaredOnly(importlib.abc.MetaPathFinder):
    def __init__(self, allowed: set[str], forbidden: set[str]) -> None:
        self.allowed = allowed | set(sys.stdlib_module_names) | {"nhsmc_ros", "__main__"}
        self.forbidden = forbidden

    def find_spec(self, fullname, path=None, target=None):
        top = fullname.split(".")[0]
        if fullname in self.forbidden or top in self.forbidden:
            raise ModuleNotFoundError(f"{fullname} must not be imported here", name=fullname)
        if top not in self.allowed and not top.startswith("_"):
            raise ModuleNotFoundError(f"No module named {fullname!r} (undeclared dependency)",
                                      name=fullname)
        return None


def main() -> None:
    allowed, forbidden = set(json.loads(sys.argv[1])), set(json.loads(sys.argv[2]))
    module = sys.argv[3]
    sys.meta_path.insert(0, DeclaredOnly(allowed, forbidden))
    sys.argv = [module, *sys.argv[4:]]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
