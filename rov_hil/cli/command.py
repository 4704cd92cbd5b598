"""How a command is declared: its options, its frozen configuration, the rules saying which
options apply together, and the function that runs it.

    @dataclass(frozen=True)
    class KeygenConfig:              # one field per option, named as argparse names its dest
        file: Path
        force: bool

    def register(sub):
        p = sub.add_parser("keygen", ...)
        p.add_argument("file", type=OutputFile("signing key"))
        p.add_argument("--force", action="store_true")
        declare(p, KeygenConfig, run, rules=(...))

    def run(config: KeygenConfig) -> int: ...

rov_hil.cli.main parses the command line, builds the config (config_from: the one place that
reads argparse's Namespace), checks the rules and the outputs, and calls run(config). The
run passes plain keywords to the rooms below, so nothing under the CLI sees argparse.

An option is *given* when its value differs from its default (a flag set, a value typed);
an option given at its default value is the same as not given.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rov_hil.errors import UserError


@dataclass(frozen=True)
class Rule:
    """Where one option applies: refused in one line (`says`) when given anywhere else.

    only_with: the option applies only when one of these conditions holds; not_with: it does
    not apply when any of them holds. A condition is an option's field ('sim': given) or a
    field and a value ('manoeuvre=survey'). `says` is formatted with the config's fields
    ('{script}') and names the option. inert: values of the option that change nothing
    (`--gamepad none`), never refused.
    """

    option: str
    says: str
    only_with: tuple[str, ...] = ()
    not_with: tuple[str, ...] = ()
    inert: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Declared:
    """A command as rov_hil.cli.main runs it (what declare() attaches to its parser)."""

    config: type
    run: Callable[[Any], int]
    rules: tuple[Rule, ...]
    defaults: dict[str, Any]
    flags: dict[str, str]  # field -> its option as typed ('--no-rrd'), for the contract test

    def config_from(self, args: argparse.Namespace):
        """The command's frozen configuration from the parsed command line (lists as tuples)."""
        return self.config(**{f.name: _frozen(getattr(args, f.name)) for f in dataclasses.fields(self.config)})

    def given(self, config, name: str) -> bool:
        return getattr(config, name) != self.defaults[name]

    def holds(self, config, condition: str) -> bool:
        name, is_value, value = condition.partition("=")
        if is_value:
            return str(getattr(config, name)) == value
        return self.given(config, name)

    def check(self, config) -> None:
        """Refuse, in one line, the first option given where its rule says it does not apply."""
        for rule in self.rules:
            if not self.given(config, rule.option) or getattr(config, rule.option) in rule.inert:
                continue
            missing = rule.only_with and not any(self.holds(config, c) for c in rule.only_with)
            if missing or any(self.holds(config, c) for c in rule.not_with):
                raise UserError(rule.says.format_map({f.name: getattr(config, f.name)
                                                      for f in dataclasses.fields(config)}))


def _frozen(value):
    return tuple(value) if isinstance(value, list) else value


def declare(parser: argparse.ArgumentParser, config: type, run: Callable[[Any], int],
            rules: tuple[Rule, ...] = ()) -> None:
    """Attach the command's config class, rules and run function to its (leaf) parser.

    Every option's dest must be a field of the config and every field an option, a field's
    default (where it has one) the option's, and every rule must name fields: a mismatch is
    a mistake in the command, raised at once."""
    dests = {a.dest: a for a in parser._actions if not isinstance(a, argparse._HelpAction)}
    names = {f.name for f in dataclasses.fields(config)}
    if set(dests) != names:
        raise TypeError(f"{config.__name__}: fields {sorted(names)} != options {sorted(dests)}")
    for f in dataclasses.fields(config):
        if f.default is not dataclasses.MISSING and f.default != _frozen(parser.get_default(f.name)):
            raise TypeError(f"{config.__name__}.{f.name}: default {f.default!r} is not the option's "
                            f"{parser.get_default(f.name)!r}")
    for rule in rules:
        for name in (rule.option, *(c.partition("=")[0] for c in rule.only_with + rule.not_with)):
            if name not in names:
                raise TypeError(f"{config.__name__}: a rule names '{name}', not an option")
    parser.set_defaults(declared=Declared(
        config=config, run=run, rules=tuple(rules),
        defaults={name: _frozen(parser.get_default(name)) for name in names},
        flags={name: (a.option_strings[0] if a.option_strings else name) for name, a in dests.items()}))
