"""LTL layer: formulas, parsing, LTL-to-Buchi translation, HOA I/O and direct LTL semantics (pure core).

Note: ``taskupdate_ros.ltl.translate`` is the function; the module of the same name is reachable as
``sys.modules["taskupdate_ros.ltl.translate"]`` or ``from taskupdate_ros.ltl.translate import ...``.
"""

from ..errors import LTLSyntaxError
from .buchi import Buchi, Guard
from .formula import Formula
from .hoa import from_hoa, to_hoa
from .parser import parse
from .rewrite import nnf, simplify
from .semantics import holds
from .translate import translate

__all__ = ["parse", "Formula", "translate", "holds", "Buchi", "Guard", "to_hoa", "from_hoa", "LTLSyntaxError",
           "nnf", "simplify"]
