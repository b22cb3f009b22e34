#!/usr/bin/env bash
# The retraining steps of .github/workflows/retrain.yml, one function each, so that the very same
# steps run in CI and on a lab machine (tests/test_workflows.py runs them against a local folder remote
# and a local bare git "origin"):
#
#   scripts/ci-retrain.sh STEP...
#
#   remote    the DVC remote from DVC_REMOTE_URL (in .dvc/config.local)
#   pull      dvc pull of the checked-out dvc.lock, missing outputs allowed (repro rebuilds them)
#   repro     dvc repro
#   push      dvc push: every output of the new dvc.lock onto the DVC remote
#   register  the exported models into MLflow
#   branch    the trace in git: the new dvc.lock (and the .gitignore files and git-kept outputs DVC
#             wrote) committed on a new branch whose parent is the checked-out commit, pushed to
#             RETRAIN_GIT_REMOTE; the pull request's body (metrics and params diff) in RETRAIN_PR_BODY.
#             Refused unless the workspace is what the lock says and the DVC remote has all of it;
#             nothing changed (the lock is the checked-out one): no commit, no branch, exit 0
#   pr        the pull request of that branch (`gh pr create`; GH_TOKEN): nothing when no branch was pushed
#   report    metrics, params and plots against BASELINE_REF in the job summary
#   release   the tag job: dvc pull of what the checked-out dvc.lock names (DVC_RELEASE_TARGETS and
#             their upstream stages), nothing missing allowed, then `dvc status` of those stages must be
#             clean: a lock that is not what this commit's code and params produce (a retraining whose
#             pull request is not merged) stops the release
#   all       remote pull repro push register branch report (not pr: it needs GitHub; not release)
#
# Environment:
#   DVC_REMOTE_URL       the DVC remote: s3://..., gs://..., azure://..., ssh://..., or a local folder
#                        (remote, pull, push, branch and release need it; its credentials come the
#                        remote's usual way, e.g. AWS_ACCESS_KEY_ID/AWS_SECRET_ACCESS_KEY)
#   DVC_REMOTE_NAME      the remote's name (default: ci); written to .dvc/config.local, never committed
#   MLFLOW_TRACKING_URI  where `gazemimic register` registers (default: the embedded sqlite:///mlflow.db)
#   BASELINE_REF         the git revision that the report compares with (default: main)
#   DVC_REPRO_ARGS       extra arguments for `dvc repro` (e.g. a stage name, or --force)
#   RETRAIN_GIT_REMOTE   the git remote the branch is pushed to (default: origin)
#   RETRAIN_BRANCH       the branch's name (default: retrain/<UTC yyyymmdd-HHMMSS>-<short base sha>)
#   RETRAIN_BASE_BRANCH  the branch the pull request goes into (default: the checked-out branch, else main)
#   RETRAIN_PR_BODY      the pull request's body, written by branch (default: reports/retrain-pr.md)
#   RETRAIN_STATE        branch's note to pr: branch, base branch, base commit (default: reports/retrain-branch.txt)
#   DVC_RELEASE_TARGETS  the stages release pulls and checks, with their upstream (default: all of dvc.yaml)
#   GITHUB_STEP_SUMMARY  the Markdown summary file (set by GitHub Actions; default: reports/ci-summary.md)
#   GITHUB_OUTPUT        step outputs (set by GitHub Actions): branch=, pushed=true|false, pr=
#   GIT_AUTHOR_NAME ...  the commit's identity; without one in git config: github-actions[bot]
#
# `dvc`, `gazemimic` (the project's venv) and `git` must be on PATH; `gh` too for pr.
set -euo pipefail

cd "$(git rev-parse --show-toplevel 2>/dev/null || (cd "$(dirname "$0")/.." && pwd))"

REMOTE_NAME="${DVC_REMOTE_NAME:-ci}"
BASELINE_REF="${BASELINE_REF:-main}"
SUMMARY="${GITHUB_STEP_SUMMARY:-reports/ci-summary.md}"
GIT_REMOTE="${RETRAIN_GIT_REMOTE:-origin}"
PR_BODY="${RETRAIN_PR_BODY:-reports/retrain-pr.md}"
STATE="${RETRAIN_STATE:-reports/retrain-branch.txt}"

say() { printf 'ci-retrain: %s\n' "$*" >&2; }

# a step output for the workflow's later steps (GITHUB_OUTPUT), when there is one
output() {
    if [ -n "${GITHUB_OUTPUT:-}" ]; then
        printf '%s=%s\n' "$1" "$2" >> "$GITHUB_OUTPUT"
    fi
}

# `dvc status` clean but for stages that are only "always changed" (register: DVC cannot see the
# MLflow store it writes to, so it always runs and is a no-op while nothing changed)
dvc_up_to_date() {
    dvc status --json "$@" | python3 -c 'import json, sys
status = json.load(sys.stdin)
sys.exit(any(v != ["always changed"] for v in status.values()))'
}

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

# the outputs dvc.lock names (its stages' `outs:` entries: also the metrics and plots), one a line
lock_outs() {
    [ -f dvc.lock ] || return 0
    awk '/^  [^ ]/ { outs = 0 }
         /^    [A-Za-z_]+:/ { outs = ($1 == "outs:") }
         outs && /^    - path: / { sub(/^    - path: /, ""); print }' dvc.lock
}

# is $1 a file that `dvc repro` writes into git: dvc.lock, a .gitignore DVC keeps for its outputs, or an
# output kept in git (cache: false) or inside one such folder?
written_by_dvc() {
    local file="$1" out
    case "$file" in
        dvc.lock | .gitignore | */.gitignore) return 0 ;;
    esac
    for out in "${LOCK_OUTS[@]}"; do
        if [ "$file" = "$out" ] || [ "${file#"$out"/}" != "$file" ]; then
            return 0
        fi
    done
    return 1
}

step_branch() {
    need_remote
    rm -f "$STATE"
    local base short base_branch branch file run_url=""
    base="$(git rev-parse --verify HEAD)"
    short="$(git rev-parse --short=8 HEAD)"
    base_branch="${RETRAIN_BASE_BRANCH:-$(git symbolic-ref --short -q HEAD || echo main)}"

    # the lock must describe this workspace, and everything it names must be on the DVC remote: the
    # branch is what the tag job and every `dvc pull` after the merge will follow
    if ! dvc_up_to_date; then
        dvc status >&2 || true
        say "branch: the workspace is not what dvc.lock says (above): run repro first; nothing committed"
        exit 1
    fi
    if ! dvc status --cloud --remote "$REMOTE_NAME" --quiet; then
        dvc status --cloud --remote "$REMOTE_NAME" >&2 || true
        say "branch: the DVC remote '$REMOTE_NAME' lacks outputs of dvc.lock (above): run push first; nothing committed"
        exit 1
    fi

    # what changed against the base: only what DVC wrote goes into the commit; anything else (an
    # uncommitted edit of params or code) would leave a lock that its own commit does not produce
    mapfile -t LOCK_OUTS < <(lock_outs)
    local -a files=() foreign=()
    while IFS= read -r file; do
        [ -n "$file" ] || continue
        if written_by_dvc "$file"; then
            files+=("$file")
        else
            foreign+=("$file")
        fi
    done < <(git diff --name-only --no-renames HEAD --
             git ls-files --others --exclude-standard -- dvc.lock .gitignore ':(glob)**/.gitignore')
    if [ "${#foreign[@]}" -gt 0 ]; then
        say "branch: files other than DVC's differ from $short: ${foreign[*]}"
        say "branch: commit them first (the lock must be what its own commit produces); nothing committed"
        exit 1
    fi
    if [ "${#files[@]}" -eq 0 ]; then
        say "branch: nothing changed (dvc.lock is the one of $short): no commit, no branch pushed"
        output pushed false
        return 0
    fi

    branch="${RETRAIN_BRANCH:-retrain/$(date -u +%Y%m%d-%H%M%S)-$short}"
    if ! git check-ref-format --branch "$branch" > /dev/null 2>&1; then
        say "branch: '$branch' is not a valid branch name"
        exit 2
    fi
    if [ -n "${GITHUB_SERVER_URL:-}" ] && [ -n "${GITHUB_REPOSITORY:-}" ] && [ -n "${GITHUB_RUN_ID:-}" ]; then
        run_url="$GITHUB_SERVER_URL/$GITHUB_REPOSITORY/actions/runs/$GITHUB_RUN_ID"
    fi

    # the pull request's body: what the new lock changes, against the base commit
    mkdir -p "$(dirname "$PR_BODY")" "$(dirname "$STATE")"
    local metrics params listed=""
    for file in "${files[@]}"; do
        listed+="${listed:+, }\`$file\`"
    done
    metrics="$(dvc metrics diff --md "$short" 2> /dev/null)" || metrics="(dvc metrics diff failed)"
    # the params changed since the lock was last committed (the last retraining): what this one is about
    local lock_rev
    lock_rev="$(git log -1 --format=%h --abbrev=8 HEAD -- dvc.lock)"
    params="$(dvc params diff --md "${lock_rev:-$short}" 2> /dev/null)" || params="(dvc params diff failed)"
    {
        echo "Retraining of \`$base_branch\` at $base${run_url:+ ($run_url)}."
        echo
        echo "One commit on $short: the \`dvc.lock\` that \`dvc repro\` wrote (files: $listed)."
        echo "Every output it names is on the DVC remote already (\`dvc push\` ran first): after the merge,"
        echo "\`dvc pull\` gets these models, and a \`v*\` tag on the merge commit (or later) packages them."
        echo
        echo "## Metrics against \`$short\`"
        echo
        echo "${metrics:-(no metric changed)}"
        echo
        echo "## Params against \`${lock_rev:-$short}\`${lock_rev:+ (the last commit of dvc.lock)}"
        echo
        echo "${params:-(no param changed)}"
    } > "$PR_BODY"

    local -a ident=()
    if [ -z "$(git config user.email || true)" ]; then  # GIT_AUTHOR_*/GIT_COMMITTER_* still win over these
        ident=(-c "user.name=github-actions[bot]" -c "user.email=41898282+github-actions[bot]@users.noreply.github.com")
    fi
    git switch --quiet -c "$branch"
    git add -- "${files[@]}"
    git "${ident[@]}" commit --quiet --only -m "Retrain $base_branch@$short: dvc.lock of dvc repro" \
        -m "Base: $base${run_url:+
Run: $run_url}
Every output this dvc.lock names was pushed to the DVC remote before this commit." -- "${files[@]}"
    git push --quiet "$GIT_REMOTE" "refs/heads/$branch:refs/heads/$branch"
    printf '%s\n%s\n%s\n' "$branch" "$base_branch" "$base" > "$STATE"
    output branch "$branch"
    output pushed true
    say "branch: $branch ($(git rev-parse --short=8 HEAD) on $short) pushed to '$GIT_REMOTE'; pull request body in $PR_BODY"
}

step_pr() {
    if [ ! -s "$STATE" ]; then
        say "pr: no retrain branch was pushed (nothing changed): no pull request"
        return 0
    fi
    local branch base_branch base url
    { read -r branch; read -r base_branch; read -r base; } < "$STATE"
    if ! command -v gh > /dev/null; then
        say "pr: gh (the GitHub CLI) is not on PATH; the branch '$branch' is pushed, open its pull request by hand"
        exit 2
    fi
    url="$(gh pr create --base "$base_branch" --head "$branch" \
        --title "Retrain $base_branch@${base:0:8}: new dvc.lock" --body-file "$PR_BODY")"
    output pr "$url"
    mkdir -p "$(dirname "$SUMMARY")"
    printf '\nPull request of the new dvc.lock: %s\n' "$url" >> "$SUMMARY"
    say "pr: $url"
}

step_release() {
    need_remote
    local -a targets=()
    # shellcheck disable=SC2206  # DVC_RELEASE_TARGETS is a list of stage names
    [ -z "${DVC_RELEASE_TARGETS:-}" ] || targets=(--with-deps ${DVC_RELEASE_TARGETS})
    if ! dvc pull --remote "$REMOTE_NAME" "${targets[@]}"; then
        say "release: the DVC remote '$REMOTE_NAME' lacks outputs that dvc.lock of $(git rev-parse --short=8 HEAD) names"
        exit 1
    fi
    if ! dvc_up_to_date "${targets[@]}"; then
        dvc status "${targets[@]}" >&2 || true
        say "release: dvc.lock of $(git rev-parse --short=8 HEAD) is not what its code and params produce (above):" \
            "merge the retrain pull request and tag its merge commit"
        exit 1
    fi
    say "release: the outputs of dvc.lock of $(git rev-parse --short=8 HEAD) pulled, and up to date"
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
        if ! dvc plots diff "$base" --out reports/plots > reports/plots.log 2>&1; then
            echo "(dvc plots diff failed: $(tail -n 1 reports/plots.log))"
        elif [ ! -d reports/plots ]; then
            echo "(no plots in this pipeline)"
        else
            echo "Rendered to \`reports/plots/index.html\` (in the \`reports\` artifact):"
            echo
            find reports/plots -type f ! -name index.html | sed 's|^reports/plots/|- |' | sort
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
        all) step_remote; step_pull; step_repro; step_push; step_register; step_branch; step_report ;;
        remote|pull|repro|push|register|branch|pr|report|release) "step_$step" ;;
        *) say "unknown step '$step' (remote pull repro push register branch pr report release all)"; exit 2 ;;
    esac
done
