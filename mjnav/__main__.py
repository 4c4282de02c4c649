from mjnav.cli import main

raise SystemExit(main())
