"""``--set KEY=VALUE`` overrides: parsing (routing is :func:`workbench.runs.route_overrides`)."""

from __future__ import annotations

from plants.validation import ConfigError

__all__ = ["parse_assignments", "read_controller_file", "settings_file_overrides"]


def _value(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def parse_assignments(items: list[str] | None) -> dict:
    """Parse ``["KEY=VALUE", ...]`` into a dict (numbers and true/false converted, others kept as text)."""
    result = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        result[key.strip()] = _value(value.strip())
    return result


def read_controller_file(path, where: str) -> tuple[str, dict]:
    """(controller name, settings) of the ``[controller]`` table of TOML file ``path`` (what ``workbench tune``
    writes as ``tuned.toml``); ``where`` names the option or key that gave the file, in errors."""
    from pathlib import Path

    from plants.validation import check_keys, read_toml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{where} {str(path)!r}: no such file")
    table = read_toml(path, "controller settings")
    check_keys(f"{where} {path}", table, ("controller",), ())
    controller = table["controller"]
    check_keys(f"{where} {path}: controller", controller, ("name",), tuple(k for k in controller if k != "name"))
    settings = {k: v for k, v in controller.items() if k != "name"}
    return str(controller["name"]), settings


def settings_file_overrides(path, controller: str) -> dict:
    """``--set-file PATH``: the file's controller settings as ``controller.KEY`` overrides, for ``controller``
    (the file must be for that controller)."""
    name, settings = read_controller_file(path, "--set-file")
    if name != controller:
        raise ConfigError(f"--set-file {path}: holds settings of {name!r}, but --controller is {controller!r}; "
                          f"expected --controller {name}")
    return {f"controller.{k}": v for k, v in settings.items()}
