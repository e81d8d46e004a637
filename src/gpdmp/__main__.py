from gpdmp.cli import main

main()
