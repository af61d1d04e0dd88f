"""The kernels' disk cache is stamped with every kernel source of the package, so that
a kernel inlining a function of another module never runs that function's old code."""

from __future__ import annotations

import shutil

from millsim import config
from millsim.engine import integrators, store


def test_a_kernel_cache_is_stamped_with_every_kernel_source():
    for kernel in (store.book_ended, integrators.advance, integrators.build_lists):
        locator = kernel._cache._impl.locator
        assert type(locator).__name__ == "_PackageStampLocator"
        assert locator.get_source_stamp() == config.kernel_sources_stamp()


def test_the_stamp_changes_with_any_kernel_module_and_only_with_those(tmp_path, monkeypatch):
    pkg = tmp_path / "millsim"
    shutil.copytree(config._PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(config, "_PACKAGE", pkg)
    first = config.kernel_sources_stamp()
    assert first == config.kernel_sources_stamp()
    (pkg / "cli.py").write_text((pkg / "cli.py").read_text() + "\n# no kernel here\n")
    assert config.kernel_sources_stamp() == first
    store_py = pkg / "engine" / "store.py"
    store_py.write_text(store_py.read_text() + "\n# a kernel module changed\n")
    assert config.kernel_sources_stamp() != first
