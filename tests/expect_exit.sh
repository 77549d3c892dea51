#!/usr/bin/env bash
# expect_exit.sh CODE REGEX COMMAND...: runs COMMAND and passes if it exits with CODE and its
# combined output matches the extended regular expression REGEX.
set -u
expected_code=$1 regex=$2
shift 2
output=$("$@" 2>&1)
code=$?
if [ "$code" -ne "$expected_code" ]; then
  printf 'exit code %s, expected %s; output:\n%s\n' "$code" "$expected_code" "$output"
  exit 1
fi
if ! grep -Eq -- "$regex" <<<"$output"; then
  printf 'output does not match /%s/:\n%s\n' "$regex" "$output"
  exit 1
fi
echo "ok: exit $code, output matches /$regex/"
