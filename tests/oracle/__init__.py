"""The controller written as the equations in plain numpy: the oracle of the compiled one.

Not part of the product: :mod:`controller_service.controller` is the controller that runs.
These modules are its readable twin, kept line for line to the paper's equations and the paper
notes, and the tests hold every compiled kernel to them (tests/test_oracle.py). They take the
package's constants and derived limits (authority, servo constants, integral bounds, the output
layout) from the package, so both sides work from the same numbers.
"""
