from scenario_risk.cli import main

raise SystemExit(main())
