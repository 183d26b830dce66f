# done_run <run folder>: succeeds when that run's metrics.json says it completed (sourced by task_loop.sh, gather_seeds.sh).
done_run() { python -c "import json,sys; sys.exit(0 if json.load(open('$1/metrics.json')).get('status')=='completed' else 1)" 2>/dev/null; }
