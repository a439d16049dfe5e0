from tb3nav.cli import main

raise SystemExit(main())
