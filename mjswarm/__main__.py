from mjswarm.cli import main

raise SystemExit(main())
