from .cli.main import main

main()  # the console script's entry: an ErgocapError or OSError that escapes a command is one line
