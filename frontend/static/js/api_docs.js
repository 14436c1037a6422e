// API page: Swagger UI from the app's own copy (/vendor/swagger-ui), inside the app's nav.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const url = pageData().openapiUrl || "/openapi.json";
  // The schema list at the bottom is long; each operation shows its own schemas.
  // eslint-disable-next-line no-undef
  window.ui = SwaggerUIBundle({ url, dom_id: "#swagger-ui", deepLinking: true, defaultModelsExpandDepth: -1 });
});
