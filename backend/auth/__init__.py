"""Sign-in, roles, scoped API keys, patient access and the audit log.

- ``passwords``: argon2id hashing (argon2-cffi).
- ``tokens``: random secrets and their SHA-256 digests; the CSRF token.
- ``scopes``: the scope names, the roles' scope sets, the scope each route needs.
- ``principal``: who is calling (user session or API key), resolved from a request.
- ``access``: which patients a principal may see.
- ``audit``: the append-only audit log and the middleware that writes it.
- ``throttle``: back-off for failed sign-ins.
- ``service``: users, keys, sessions and grants (used by the API and the CLI).
- ``bootstrap``: the first ``admin`` account.
- ``web``: security headers and the offline API docs page.
- ``cli``: ``exotune users ...`` and ``exotune apikey ...``.
"""
