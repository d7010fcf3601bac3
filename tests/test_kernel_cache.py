"""The compiled kernels' cache is keyed by the source: an edit anywhere recompiles."""

import numba

from delfly_gym import kernel_cache


def test_the_cache_directory_is_named_after_the_source(tmp_path, monkeypatch):
    pkg = tmp_path / "toy_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("X = 1\n")
    (pkg / "layout.py").write_text("N = 3\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(kernel_cache, "_ROOT_ENV", str(tmp_path / "cache"))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    first = kernel_cache.source_digest(["toy_pkg"])
    assert kernel_cache.source_digest(["toy_pkg"]) == first  # stable
    (pkg / "layout.py").write_text("N = 4\n")  # a layout constant edited in another module
    second = kernel_cache.source_digest(["toy_pkg"])
    assert second != first
    path = kernel_cache.use_source_keyed_cache(["toy_pkg"])
    assert path == tmp_path / "cache" / second and path.is_dir()
    assert numba.config.CACHE_DIR == str(path)


def test_the_package_uses_it():
    assert numba.config.CACHE_DIR.startswith(str(kernel_cache.cache_root()))
