"""Identities, signed envelopes and content checks of the team's messages (pure: no transport, no I/O
beyond the key and team files).

- :mod:`.keys`: Ed25519 key pairs, the team file (members, roles, public keys), keystores on disk;
- :mod:`.envelope`: the canonical encoding, :class:`Signer` and :class:`Verifier` (signature, role, replay);
- :mod:`.content`: checks of an allocation / token against what the receiver knows;
- :mod:`.text`: control characters stripped from remote text before it is shown.
"""

from taskupdate_ros.security.envelope import (
    AUTH_FIELD,
    FORGED,
    AuthError,
    SignatureMemo,
    Signer,
    Verifier,
    canonical,
)
from taskupdate_ros.security.keys import KeyError_, Member, Security, Team, generate_team, load_security
from taskupdate_ros.security.text import clean

__all__ = ["AUTH_FIELD", "FORGED", "AuthError", "KeyError_", "Member", "Security", "SignatureMemo",
           "Signer",
           "Team", "Verifier", "canonical", "clean", "generate_team", "load_security"]
