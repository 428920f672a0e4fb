"""One module per `chladni` subcommand: ``register(subparsers, common)`` adds the parser.

Keep these modules light: import heavy libraries inside ``run``.
"""
