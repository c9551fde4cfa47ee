from printprep.cli import main

main()
