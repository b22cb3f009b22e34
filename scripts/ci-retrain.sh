#!/usr/bin/env bash
# The retraining steps of .github/workflows/retrain.yml, one function each, so that the very same
# steps run in CI and on a lab machine (tests/test_workflows.py runs them against a local folder remote):
#
#   scripts/ci-retrain.sh STEP...      STEP: remote pull repro push register report, or all (in that order)
#
# Environment:
#   DVC_REMOTE_URL       the DVC remote: s3://..., gs://..., azure://..., ssh://..., or a local folder
#                        (remote, pull and push need it; its credentials come the remote's usual way,
#                        e.g. AWS_ACCESS_KEY_ID/AWS_SECRET_ACCESS_KEY)
#   DVC_REMOTE_NAME      the remote's name (default: ci); written to .dvc/config.local, never committed
#   MLFLOW_TRACKING_URI  where `gazemimic register` registers (default: the embedded sqlite:///mlflow.db)
#   BASELINE_REF         the git revision that metrics, params and plots are compared with (default: main)
#   DVC_REPRO_ARGS       extra arguments for `dvc repro` (e.g. a stage name, or --force)
#   GITHUB_STEP_SUMMARY  the Markdown summary file (set by GitHub Actions; default: reports/ci-summary.md)
#
# `dvc`, `gazemimic` (the project's venv) and `git` must be on PATH.
set -euo pipefail

cd "$(git rev-parse --show-toplevel 2>/dev/null || (cd "$(dirname "$0")/.." && pwd))"

REMOTE_NAME="${DVC_REMOTE_NAME:-ci}"
BASELINE_REF="${BASELINE_REF:-main}"
SUMMARY="${GITHUB_STEP_SUMMARY:-reports/ci-summary.md}"

say() { printf 'ci-retrain: %s\n' "$*" >&2; }

need_remote() {
    if [ -z "${DVC_REMOTE_URL:-}" ]; then
        say "DVC_REMOTE_URL is not set (in GitHub: the DVC_REMOTE_URL secret)"
        exit 2
    fi
}

step_remote() {
    need_remote
    dvc remote add --local --force --default "$REMOTE_NAME" "$DVC_REMOTE_URL"
    say "DVC remote '$REMOTE_NAME' set (in .dvc/config.local)"
}

step_pull() {
    need_remote
    # the first run of a fork has nothing on its remote yet: missing outputs are rebuilt by repro
    dvc pull --remote "$REMOTE_NAME" --allow-missing
}

step_repro() {
    # shellcheck disable=SC2086  # DVC_REPRO_ARGS is a list of arguments
    dvc repro ${DVC_REPRO_ARGS:-}
}

step_push() {
    need_remote
    dvc push --remote "$REMOTE_NAME"
}

step_register() {
    # dvc.yaml's own `register` stage (run by repro) keeps models/registry.json a DVC output; this step
    # then only makes sure it is up to date. Without that stage, the exported models are registered here.
    if dvc stage list --name-only 2> /dev/null | grep -qx register; then
        dvc repro register
        say "register: done by the dvc stage 'register' (models/registry.json)"
    elif compgen -G "models/*/*/model.onnx" > /dev/null; then
        gazemimic register --models models
    else
        say "register: no exported models (models/*/*/model.onnx): nothing to register"
    fi
}

step_report() {
    mkdir -p reports "$(dirname "$SUMMARY")"
    local base="$BASELINE_REF"
    if ! git rev-parse --verify --quiet "$base^{commit}" > /dev/null; then
        say "report: no git revision '$base' to compare with: HEAD instead"
        base=HEAD
    fi
    {
        echo "## Retraining: metrics against \`$base\`"
        echo
        dvc metrics diff "$base" --md || echo "(dvc metrics diff failed)"
        echo
        echo "## Params against \`$base\`"
        echo
        dvc params diff "$base" --md || echo "(dvc params diff failed)"
        echo
        echo "## Plots against \`$base\`"
        echo
        if dvc plots diff "$base" --out reports/plots > reports/plots.log 2>&1; then
            echo "Rendered to \`reports/plots/index.html\` (in the \`reports\` artifact):"
            echo
            find reports/plots -type f ! -name index.html | sed 's|^reports/plots/|- |' | sort
        else
            echo "(dvc plots diff failed: $(tail -n 1 reports/plots.log))"
        fi
        if [ -f models/registry.json ]; then
            echo
            echo "## Registry"
            echo
            echo '```json'
            cat models/registry.json
            echo '```'
        fi
    } >> "$SUMMARY"
    cp dvc.lock reports/dvc.lock 2> /dev/null || true
    say "report: summary in $SUMMARY, plots in reports/plots"
}

if [ "$#" -eq 0 ]; then
    set -- all
fi
for step in "$@"; do
    case "$step" in
        all) step_remote; step_pull; step_repro; step_push; step_register; step_report ;;
        remote|pull|repro|push|register|report) "step_$step" ;;
        *) say "unknown step '$step' (remote pull repro push register report all)"; exit 2 ;;
    esac
done
