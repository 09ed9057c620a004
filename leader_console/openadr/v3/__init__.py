"""The OpenADR 3 VEN: our own client on the published OpenAPI specification (docs/openadr.md)."""
