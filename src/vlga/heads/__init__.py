"""Read-out heads and their losses: small modules the experts compose; importing this package imports none."""
