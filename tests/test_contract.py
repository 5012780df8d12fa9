"""Every registered plugin passes the contract checks of its kind."""

from stochshape.testing import parametrize_with_checks, registered_classes


@parametrize_with_checks(registered_classes())
def test_contract(check):
    check()
