from mocap_cli.app import main

main()
