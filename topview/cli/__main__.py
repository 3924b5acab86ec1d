from topview.cli import main

raise SystemExit(main())
