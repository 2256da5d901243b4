// lfm-serve's URL scheme, as `src/routes.rs` names it (a test there reads
// this file and compares). `{name}` is an archive's name without `.lfm`.

export const ROUTES = {
  health: '/healthz',
  list: '/api/archives',
  file: '/archives/{name}.lfm',
  manifest: '/api/archives/{name}',
  stream: '/api/archives/{name}/stream',
};

/**
 * The path of route `kind` for archive `name`, relative to the page's folder
 * (no leading slash), so the viewer works under any prefix.
 */
export function route(kind, name = '') {
  return ROUTES[kind].slice(1).replace('{name}', encodeURIComponent(name));
}
