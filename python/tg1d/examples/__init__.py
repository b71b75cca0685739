"""Shipped examples.

* ``spec7.toml`` with its CSV data (SPEC section 7 truth): one vessel, beta estimated;
* ``bifurcation.toml`` (a network: the Boileau et al. 2015 aortic bifurcation, the iliac
  resistances r1 estimated from a twin's data made by ``make_bifurcation_example.py``);
* ``boileau_bifurcation/``: the inflow and the 3-D results of that benchmark
  (``tg1d demo --bifurcation``, :mod:`tg1d.bifurcation`).

``tg1d run $(python -c "import tg1d.examples as e; print(e.SPEC7)")``
"""

from pathlib import Path

#: the example configuration (beta estimated from 3 sections x 100 instants)
SPEC7 = Path(__file__).with_name("spec7.toml")
#: the network example configuration (two Windkessel resistances of a bifurcation estimated)
BIFURCATION = Path(__file__).with_name("bifurcation.toml")
