from vagn.cli import main

main()
