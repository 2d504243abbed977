"""The public face, ``swimmer/__init__.py``: the names a user imports from ``swimmer`` alone, loaded lazily
(PEP 562), and ``Swimmer(..., model=...)``, which takes any object that follows the ``InertiaModel``
contract (``swimmer.fluid.surrogate``) for its chain and refuses one for another chain."""

import ast
import importlib
import json
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import swimmer
from swimmer.model.chain import Chain

#: each public name and the module that defines it (the layers of ``swimmer/__init__.py``)
PUBLIC = {
    "Chain": "swimmer.model.chain",
    "Swimmer": "swimmer.motion.equations",
    "simulate": "swimmer.motion.integrator",
    "Stepper": "swimmer.motion.integrator",
    "SimulationError": "swimmer.motion.integrator",
    "Trajectory": "swimmer.motion.trajectory",
    "InertiaModel": "swimmer.fluid.surrogate",
    "added_mass": "swimmer.fluid.added_mass",
    "coast_data": "swimmer.stability.linear",
    "jacobian": "swimmer.stability.linear",
    "analyse": "swimmer.stability.linear",
    "Stability": "swimmer.stability.linear",
    "stability_map": "swimmer.stability.maps",
}


def test_all_lists_the_public_names():
    """``__all__`` is the version and exactly the names above, no more (a star import gives just these)."""
    assert sorted(swimmer.__all__) == sorted(["__version__", *PUBLIC])
    assert isinstance(swimmer.__version__, str) and swimmer.__version__.count(".") == 2


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_each_public_name_is_the_object_of_its_module(name):
    """``swimmer.NAME`` is the very object ``NAME`` of the module that defines it (not a copy or a
    wrapper), and that module is where the object says it was defined."""
    obj = getattr(swimmer, name)
    assert obj is getattr(importlib.import_module(PUBLIC[name]), name)
    assert obj.__module__ == PUBLIC[name]


def test_added_mass_is_the_function_not_its_module():
    """``swimmer.added_mass`` shares its name with the module ``swimmer.fluid.added_mass``: the face gives
    the function."""
    assert callable(swimmer.added_mass) and not isinstance(swimmer.added_mass, type(swimmer))


def test_an_unknown_name_raises_attribute_error_naming_it():
    """A name not in the face is an ``AttributeError`` that names it (so ``hasattr`` is false and
    ``from swimmer import X`` an ``ImportError``); a module of the core is not a public name."""
    with pytest.raises(AttributeError, match=r"^module 'swimmer' has no attribute 'Swimer'$"):
        swimmer.Swimer  # noqa: B018
    assert not hasattr(swimmer, "ChebyshevInertia")
    with pytest.raises(ImportError, match="DirectInertia"):
        from swimmer import DirectInertia  # noqa: F401


def test_dir_lists_the_public_names():
    """``dir(swimmer)`` shows the lazy names before they are loaded (tab completion finds them)."""
    listed = dir(swimmer)
    assert set(PUBLIC) <= set(listed) and "__version__" in listed
    assert listed == sorted(listed)


def test_star_import_gives_the_public_names():
    """``from swimmer import *`` binds every public name, each the object of its module."""
    namespace = {}
    exec("from swimmer import *", namespace)
    assert {name for name in namespace if name != "__builtins__"} == {"__version__", *PUBLIC}
    assert namespace["Chain"] is Chain


def test_import_swimmer_is_cheap_and_loads_on_first_use(tmp_path):
    """In a fresh interpreter, ``import swimmer`` loads neither numpy nor the physics (the command line
    installs its signal handling first) and asks for one BLAS thread unless the user set a count;
    the first use of a name loads its module and binds it in the package, so the next use is plain."""
    code = """
import json, os, sys
import swimmer
before = {"numpy": "numpy" in sys.modules, "core": sorted(m for m in sys.modules if m.startswith("swimmer")),
          "bound": "Swimmer" in vars(swimmer), "blas": os.environ.get("OPENBLAS_NUM_THREADS")}
swimmer.Swimmer
after = {"equations": "swimmer.motion.equations" in sys.modules, "bound": "Swimmer" in vars(swimmer),
         "maps": "swimmer.stability.maps" in sys.modules}
print(json.dumps([before, after]))
"""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                         timeout=120, check=True)
    before, after = json.loads(out.stdout)
    core = before.pop("core")  # the package and light tools only (signals), no layer of the physics
    assert "swimmer.tools.interrupts" in core and all(m == "swimmer" or m.startswith("swimmer.tools") for m in core)
    assert before == {"numpy": False, "bound": False, "blas": "1"}
    assert after == {"equations": True, "bound": True, "maps": False}
    kept = subprocess.run([sys.executable, "-c", "import os, swimmer; print(os.environ['OPENBLAS_NUM_THREADS'])"],
                          capture_output=True, text=True, env={**env, "OPENBLAS_NUM_THREADS": "3"}, cwd=tmp_path,
                          timeout=120, check=True)
    assert kept.stdout.strip() == "3"


class CountingModel:
    """A test double of the ``InertiaModel`` contract: it hands each call on to ``inner`` and counts it.
    ``chain`` (default: ``inner``'s) lets it claim another chain; ``n`` follows the claimed chain."""

    def __init__(self, inner, chain: Chain | None = None):
        self.inner = inner
        self.chain = inner.chain if chain is None else chain
        self.n = self.chain.n_hinges
        self.calls = Counter()

    def evaluate(self, theta):
        self.calls["evaluate"] += 1
        return self.inner.evaluate(theta)

    def evaluate_many(self, thetas):
        self.calls["evaluate_many"] += 1
        return self.inner.evaluate_many(thetas)


@pytest.fixture(scope="module")
def default():
    """The two-link swimmer of the README's example, with the model ``inertia_model`` picks."""
    return swimmer.Swimmer(b=0.1, k=[0.35])


def test_an_injected_model_is_used_and_agrees_to_round_off(default):
    """``Swimmer(model=double)`` keeps the double and calls it (the kernel calls back), for the right-hand
    side and the conserved quantities; with a double that wraps the default model, the right-hand side at
    several states, the energy and momenta, and a whole run to ``t = 1`` are the default's to round-off
    (the default's surrogate is evaluated in C, the double's in numpy)."""
    double = CountingModel(default.model)
    custom = swimmer.Swimmer(b=0.1, k=[0.35], model=double)
    assert custom.model is double
    states = [default.state(theta=[0.1]), default.state(theta=[-0.3], dtheta=[0.2], u=0.8, v=0.1, omega=-0.05,
                                                         pose=(1.0, -2.0, 0.7))]
    for y in states:
        np.testing.assert_allclose(custom.rhs(0.0, y), default.rhs(0.0, y), rtol=1e-13, atol=1e-16)
    assert double.calls["evaluate"] == len(states)
    np.testing.assert_allclose(custom.conserved(np.array(states)).E, default.conserved(np.array(states)).E,
                               rtol=1e-14)
    assert double.calls["evaluate"] == 2 * len(states)
    run, reference = (swimmer.simulate(s, states[0], t_end=1.0) for s in (custom, default))
    np.testing.assert_allclose(run.y, reference.y, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(run.conserved.h, reference.conserved.h, rtol=1e-12, atol=1e-16)
    assert double.calls["evaluate"] >= run.nfev


def test_the_model_is_really_the_one_integrated(default):
    """A double that scales the whole mass matrix by 1.5 (its derivatives too: a consistent model, of a
    denser swimmer in a denser fluid) gives other accelerations: ``Swimmer`` integrates the model it is
    given, not its own."""
    class Denser(CountingModel):
        def evaluate(self, theta):
            m = super().evaluate(theta)
            return type(m)(1.5 * m.body, 1.5 * m.fluid, 1.5 * m.d_matrix)

    y = default.state(theta=[0.2], dtheta=[0.1])
    denser = swimmer.Swimmer(b=0.1, k=[0.35], model=Denser(default.model))
    a, a_default = denser.rhs(0.0, y), default.rhs(0.0, y)
    np.testing.assert_array_equal(a[default.layout.theta], a_default[default.layout.theta])  # dtheta/dt: the state's
    assert not np.allclose(a[default.layout.dtheta], a_default[default.layout.dtheta], rtol=1e-3, atol=0)


@pytest.mark.parametrize("chain", [Chain(0.2, 1.1, 2), Chain(0.1, 1.2, 2), Chain(0.1, 1.1, 3)])
def test_a_model_of_another_chain_is_refused_naming_model(default, chain):
    """A model for another ``b``, ``l`` or number of links is a ``ValueError`` that names ``model`` and both
    chains (it would integrate another swimmer's fluid)."""
    with pytest.raises(ValueError, match=r"^model: it models the chain Chain\(") as err:
        swimmer.Swimmer(b=0.1, k=[0.35], model=CountingModel(default.model, chain))
    assert str(chain) in str(err.value) and str(default.chain) in str(err.value)


def test_an_object_without_a_chain_is_refused(default):
    """Something that does not follow the contract at all (no ``chain``) is refused the same way."""
    with pytest.raises(ValueError, match=r"^model: it models the chain None, not this swimmer's Chain\(b=0.1"):
        swimmer.Swimmer(b=0.1, k=[0.35], model=object())


def test_a_model_whose_n_disagrees_with_its_chain_is_refused(default):
    """The contract's ``n`` is ``chain.n_links - 1``: a model claiming the right chain but two hinges is
    refused too."""
    double = CountingModel(default.model)
    double.n = 2
    with pytest.raises(ValueError, match=r"^model: "):
        swimmer.Swimmer(b=0.1, k=[0.35], model=double)


def test_the_docstring_example_runs_from_swimmer_alone():
    """The package docstring's example (the README's), shortened to ``t = 1``: every name from ``swimmer``,
    the run samples every 0.01 and the two-link coast at ``k = 0.35`` is linearly stable."""
    from swimmer import Swimmer, analyse, coast_data, jacobian, simulate

    s = Swimmer(b=0.1, k=[0.35])
    run = simulate(s, s.state(theta=[0.1]), t_end=1.0)
    assert run.t.shape == (101,) and run.t[-1] == 1.0
    A = jacobian(coast_data(0.1, 1.1, 2), k=[0.35])
    assert A.shape == (5, 5) and analyse(A).stable


def test_the_readmes_example_imports_only_swimmer_and_prints_what_its_comments_say():
    """The README's Python example, run as written (T = 80): every import is from ``swimmer``, and it prints
    the largest hinge angle and the verdict its comments give."""
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) == 1
    example = blocks[0]
    imported = [n.module if isinstance(n, ast.ImportFrom) else a.name
                for n in ast.walk(ast.parse(example)) if isinstance(n, (ast.Import, ast.ImportFrom))
                for a in n.names]
    assert imported and set(imported) == {"swimmer"}
    run = subprocess.run([sys.executable, "-c", example], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    printed = run.stdout.split("\n")
    assert f"{float(printed[0]):.4f}" == "0.4065"           # "# largest hinge angle: 0.4065 rad"
    verdict, frequency = printed[1].split()
    assert verdict == "True" and frequency.startswith("0.13530")  # "# True 0.13530..."
