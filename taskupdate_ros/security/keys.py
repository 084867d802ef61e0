"""Ed25519 identities of the team: key pairs, the team file, keystores on disk.

A **team file** (YAML, public, safe to share) lists every member, its role and its public key::

    version: 1
    members:
      - {id: robot1, role: robot, public_key: <base64 of the 32 raw bytes>}
      - {id: operator, role: operator, public_key: ...}

A **private key file** (``<id>.key``, PEM PKCS#8, mode 0600) holds one member's private key.  A
**keystore** is a directory with ``team.yaml`` and one ``<id>.key`` per member (``taskupdate keys init``);
a deployment copies to each robot only its own key and the team file.  Roles (``kinds.ROLES``; which kinds each
may sign: ``kinds.KINDS``): ``robot`` (every kind a robot sends), ``operator`` (injects tasks and cancels its own:
``new_task``, ``cancel``), ``supervisor`` (an operator that may also cancel every operator's task:
``kinds.CANCEL_ANY``) and ``body`` (a robot's body: ``step_feedback``).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import os
import stat
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from cryptography.exceptions import UnsupportedAlgorithm
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.kinds import CANCEL_ANY, ROLES  # the roles a message kind may be signed by (kinds.py)
from taskupdate_ros.security import ed25519

TEAM_FILE = "team.yaml"
KEY_SUFFIX = ".key"
TEAM_VERSION = 1


class KeyError_(TaskUpdateError):  # noqa: N801 (KeyError is a builtin)
    """A key or team file that is missing, unreadable, too open or malformed (one line naming it)."""


@dataclass(frozen=True)
class Member:
    id: str
    role: str
    public_key: Ed25519PublicKey

    def public_b64(self) -> str:
        return public_b64(self.public_key)

    def public_raw(self) -> bytes:
        """The 32 raw bytes of the public key (computed once)."""
        raw = self.__dict__.get("_raw")
        if raw is None:
            raw = self.public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
            object.__setattr__(self, "_raw", raw)
        return raw


def public_b64(key: Ed25519PublicKey) -> str:
    raw = key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return base64.b64encode(raw).decode("ascii")


@dataclass
class Team:
    """Every member of the team by id (the team file)."""

    members: dict[str, Member] = field(default_factory=dict)
    source: str = "<memory>"

    def role(self, member: str) -> str | None:
        m = self.members.get(member)
        return m.role if m is not None else None

    def key(self, member: str) -> Ed25519PublicKey | None:
        m = self.members.get(member)
        return m.public_key if m is not None else None

    def robots(self) -> list[str]:
        return sorted(m.id for m in self.members.values() if m.role == "robot")

    def cancellers(self) -> frozenset[str]:
        """The members whose role may cancel any operator's task (``kinds.CANCEL_ANY``: supervisors)."""
        return frozenset(m.id for m in self.members.values() if m.role in CANCEL_ANY)

    def identify(self, private_key: Ed25519PrivateKey) -> str | None:
        """The member whose public key matches ``private_key``."""
        mine = public_b64(private_key.public_key())
        return next((m.id for m in self.members.values() if m.public_b64() == mine), None)

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical team file (members, roles, keys; not comments or layout): robots
        announce it in every heartbeat and count as members only robots whose team file is the same."""
        memo = self.__dict__.get("_digest")
        if memo is not None and memo[0] == len(self.members):  # (members are only ever added, by tests)
            return str(memo[1])
        body = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        digest = hashlib.sha256(body.encode("utf-8")).hexdigest()
        self.__dict__["_digest"] = (len(self.members), digest)
        return digest

    def to_dict(self) -> dict[str, Any]:
        return {"version": TEAM_VERSION,
                "members": [{"id": m.id, "role": m.role, "public_key": m.public_b64()}
                            for m in sorted(self.members.values(), key=lambda m: (m.role, m.id))]}

    @staticmethod
    def from_dict(data: Any, source: str = "<memory>") -> Team:
        where = f"team file {source}"
        if not isinstance(data, Mapping) or not isinstance(data.get("members"), list):
            raise KeyError_(f"{where}: expected a mapping with a 'members' list")
        if data.get("version", TEAM_VERSION) != TEAM_VERSION:
            raise KeyError_(f"{where}: version {data.get('version')!r}, this program reads {TEAM_VERSION}")
        team = Team(source=source)
        for i, entry in enumerate(data["members"]):
            at = f"{where}: members[{i}]"
            if not isinstance(entry, Mapping):
                raise KeyError_(f"{at}: expected a mapping with id, role, public_key")
            mid, role, pub = entry.get("id"), entry.get("role"), entry.get("public_key")
            if not isinstance(mid, str) or not mid:
                raise KeyError_(f"{at}: 'id' must be a non-empty string")
            if role not in ROLES:
                raise KeyError_(f"{at} ({mid}): role must be one of {', '.join(ROLES)}, got {role!r}")
            if mid in team.members:
                raise KeyError_(f"{at}: member {mid!r} is listed twice")
            try:
                raw = base64.b64decode(str(pub), validate=True)
                key = Ed25519PublicKey.from_public_bytes(raw)
            except (binascii.Error, ValueError):
                raise KeyError_(f"{at} ({mid}): public_key is not the base64 of a 32-byte Ed25519 key") from None
            if ed25519.weak_public_key(raw):
                raise KeyError_(f"{at} ({mid}): public_key is a point of small order or not canonically encoded, "
                                "which no key pair gives (every signature by it would be refused)")
            team.members[mid] = Member(mid, role, key)
        return team

    @staticmethod
    def load(path: str | os.PathLike[str]) -> Team:
        p = Path(path)
        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise KeyError_(f"team file {p}: cannot be read ({exc.strerror or exc})") from None
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise KeyError_(f"team file {p}: not valid YAML ({str(exc).splitlines()[0]})") from None
        return Team.from_dict(data, str(p))

    def dump(self, path: str | os.PathLike[str]) -> None:
        text = ("# taskupdate team file: members, roles and PUBLIC keys (safe to share; `taskupdate keys init`)\n"
                + yaml.safe_dump(self.to_dict(), sort_keys=False))
        Path(path).write_text(text, encoding="utf-8")


def generate_team(robots: Iterable[str], operators: Iterable[str] = ("operator",),
                  bodies: Iterable[str] = (),
                  supervisors: Iterable[str] = ()) -> tuple[Team, dict[str, Ed25519PrivateKey]]:
    """A fresh team: one new key pair per member (in memory); ``bodies``, ``supervisors``: member ids of those
    roles."""
    team, keys = Team(), {}
    for role, ids in (("robot", robots), ("operator", operators), ("supervisor", supervisors), ("body", bodies)):
        for mid in ids:
            if mid in team.members:
                raise KeyError_(f"member {mid!r} is listed twice")
            keys[mid] = Ed25519PrivateKey.generate()
            team.members[mid] = Member(mid, role, keys[mid].public_key())
    return team, keys


def write_private_key(path: str | os.PathLike[str], key: Ed25519PrivateKey) -> None:
    """PEM PKCS#8, created with mode 0600 (never readable by group or others, not even for a moment)."""
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, pem)
    finally:
        os.close(fd)


def load_private_key(path: str | os.PathLike[str]) -> Ed25519PrivateKey:
    p = Path(path)
    try:
        st = p.stat()
        data = p.read_bytes()
    except OSError as exc:
        raise KeyError_(f"private key file {p}: cannot be read ({exc.strerror or exc})") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyError_(f"private key file {p}: mode {stat.S_IMODE(st.st_mode):04o} lets others read it "
                        "(chmod 600 it)")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise KeyError_(f"private key file {p}: owned by uid {st.st_uid}, not by this user (uid {os.getuid()}): "
                        "another account could have replaced it (chown it)")
    check_folder(p.parent, f"private key file {p}: its folder")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError, UnsupportedAlgorithm) as exc:
        raise KeyError_(f"private key file {p}: not an unencrypted PEM private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise KeyError_(f"private key file {p}: not an Ed25519 key")
    return key


def check_folder(d: Path, what: str) -> None:
    """A folder holding keys must not be writable by group or others (one could swap a key or the team file)."""
    try:
        st = d.stat()
    except OSError as exc:
        raise KeyError_(f"{what} {d}: cannot be read ({exc.strerror or exc})") from None
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
        raise KeyError_(f"{what} {d}: mode {stat.S_IMODE(st.st_mode):04o} lets others write to it (chmod 700 it)")


def write_keystore(out: str | os.PathLike[str], robots: Iterable[str],
                   operators: Iterable[str] = ("operator",), bodies: Iterable[str] = (),
                   supervisors: Iterable[str] = ()) -> Team:
    """``out/team.yaml`` and ``out/<id>.key`` (0600) for every member; ``out`` is created (mode 0700)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True, mode=0o700)
    team, keys = generate_team(robots, operators, bodies, supervisors)
    for mid, key in keys.items():
        write_private_key(d / f"{mid}{KEY_SUFFIX}", key)
    team.dump(d / TEAM_FILE)
    team.source = str(d / TEAM_FILE)
    return team


@dataclass
class Security:
    """What one process needs to sign and verify: its identity and private key, the team; or insecure.

    ``insecure``: no signature is made or checked (interop experiments only; every log line and heartbeat
    of a robot says so)."""

    member: str | None = None
    key: Ed25519PrivateKey | None = None
    team: Team | None = None
    insecure: bool = False

    @property
    def role(self) -> str | None:
        return self.team.role(self.member) if self.team is not None and self.member is not None else None

    @staticmethod
    def in_memory(team: Team, keys: Mapping[str, Ed25519PrivateKey], member: str | None, **kw: Any) -> Security:
        if member is not None and member not in keys:
            raise KeyError_(f"no key for member {member!r} in this keystore")
        return Security(member, keys[member] if member is not None else None, team, **kw)


def load_security(*, member: str | None = None, keys_dir: str | None = None, key_file: str | None = None,
                  team_file: str | None = None, insecure: bool = False, need_key: bool = True,
                  env: Mapping[str, str] | None = None, what: str = "this node") -> Security:
    """Resolve the key material from flags, then ``$TASKUPDATE_KEYS`` (a keystore directory); or insecure.

    ``keys_dir``: a keystore (``team.yaml`` and ``<member>.key``); ``key_file`` + ``team_file``: one key
    and the team file (the member is the one whose public key matches, or ``member``).  ``need_key=False``
    (watch): the team file alone verifies."""
    env = os.environ if env is None else env
    if insecure:
        return Security(member=member, insecure=True)
    if not keys_dir and not key_file and not team_file:
        keys_dir = env.get("TASKUPDATE_KEYS") or None
    if keys_dir:
        d = Path(keys_dir)
        check_folder(d, "keystore")
        team_file = team_file or str(d / TEAM_FILE)
        if need_key and not key_file:
            if member is None:
                raise KeyError_(f"keystore {d}: which member is {what}? (no id given)")
            key_file = str(d / f"{member}{KEY_SUFFIX}")
    if not team_file:
        raise KeyError_(f"{what} has no keys: pass --keys DIR (made by `taskupdate keys init`), --key FILE "
                        "--team FILE, set TASKUPDATE_KEYS=DIR, or run --insecure (no signatures)")
    team = Team.load(team_file)
    if not need_key and not key_file:
        return Security(member=member, team=team)
    if not key_file:
        raise KeyError_(f"{what}: --team given without --key FILE")
    key = load_private_key(key_file)
    owner = team.identify(key)
    if owner is None:
        raise KeyError_(f"private key file {key_file}: its public key is not in team file {team.source}")
    if member is not None and owner != member:
        raise KeyError_(f"private key file {key_file} belongs to {owner!r} in {team.source}, not to {member!r}")
    return Security(owner, key, team)
